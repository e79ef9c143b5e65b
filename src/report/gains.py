"""Comparisons: gains between rows (``A − B`` in percentage points, paired by seed and fold), per
experiment, and which rows are the paper's pipeline (so that its Table II stands beside them)."""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

from .. import paper
from .results import Group, Row, matches, setting_of, stats

#: experiment=improved: the paper's pipeline with the doubled-angle encoding
IMPROVED_PIPELINE = {**paper.PIPELINE, "angle": "sincos2"}
#: experiments whose rows the summary compares (preferred source of the paper's row first)
PAPER_ROW_PREFERENCE = ("paper_backbones", "paper", "paper_ablation", "angle_encoding", "crop_protocol",
                        "depth_placement", "splits", "resnet_gap")


def paper_figures(row: Row) -> tuple[float, float, float] | None:
    """Table II's (min, mean, max) % for a row of the paper's pipeline with one of its backbones."""
    s = row.settings
    if matches(s, paper.PIPELINE) and s.get("backbone") in paper.TABLE2:
        return paper.TABLE2[s["backbone"]]
    return None


@dataclass(frozen=True)
class GainSpec:
    """``A − B`` in percentage points: rows matching ``a`` against rows matching ``b``,
    within each combination of the other axes."""
    label: str
    a: dict
    b: dict
    paper: str = ""


def _backbone_gain(a: str, b: str) -> GainSpec:
    """``a − b`` with the difference of their Table II means as the paper's figure."""
    diff = paper.TABLE2[a][1] - paper.TABLE2[b][1]
    return GainSpec(f"{paper.BACKBONE_NAMES[a]} − {paper.BACKBONE_NAMES[b]}", {"backbone": a}, {"backbone": b},
                    f"{diff:+.1f} (means)")


_FULL = {k: paper.PIPELINE[k] for k in ("depth", "output_norm", "augmentation")}
GAIN_SPECS: dict[str, list[GainSpec]] = {
    "paper_ablation": [
        GainSpec("full pipeline − baseline (all three improvements removed)", _FULL,
                 {"depth": "none", "output_norm": False, "augmentation": "none"}, f"+{paper.IMPROVEMENTS_GAIN_PP:g}"),
        GainSpec("depth in blue (full − depth=none)", _FULL, {**_FULL, "depth": "none"}, paper.DEPTH_GAIN_PP),
        GainSpec("output normalisation (full − output_norm=false)", _FULL, {**_FULL, "output_norm": False},
                 paper.OUTPUT_NORM_GAIN_PP),
        GainSpec("augmentation (full − augmentation=none)", _FULL, {**_FULL, "augmentation": "none"}),
        GainSpec("zoom on top of rotation (full − augmentation=rotate)", _FULL, {**_FULL, "augmentation": "rotate"}),
        GainSpec("rotation on top of zoom (full − augmentation=zoom)", _FULL, {**_FULL, "augmentation": "zoom"}),
    ],
    "paper_backbones": [_backbone_gain("alexnet", "vgg19_bn"), _backbone_gain("alexnet", "resnet50")],
    "depth_placement": [
        GainSpec(f"depth={d} − depth=none (RGB)", {"depth": d}, {"depth": "none"},
                 paper.DEPTH_GAIN_PP if d == "blue" else "")
        for d in ("blue", "red", "green", "only", "rgbd4")
    ],
    "fair_ablation": [
        GainSpec("output normalisation, identity output (true − false)", {"output_norm": True},
                 {"output_norm": False}, f"{paper.OUTPUT_NORM_GAIN_PP} (with Tanh)"),
    ],
    "angle_encoding": [GainSpec("angle sincos2 − sincos", {"angle": "sincos2"}, {"angle": "sincos"})],
    "crop_protocol": [
        GainSpec("GT-centred − image-centred crop (the labels' help)", {"crop_center": "gt"},
                 {"crop_center": "image"}),
        GainSpec("GT-centred − depth-found crop", {"crop_center": "gt"}, {"crop_center": "depth"}),
        GainSpec("angle sincos2 − sincos (improved − paper)", {"angle": "sincos2"}, {"angle": "sincos"}),
    ],
    "resnet_gap": [
        GainSpec("BatchNorm statistics train − eval", {"bn": "train"}, {"bn": "eval"}),
        GainSpec("pool spatial (4x4) − native", {"pool": "spatial"}, {"pool": "native"}),
    ],
    "splits": [
        GainSpec("image − sequential split", {"split": "image"}, {"split": "sequential"}),
        GainSpec("object − sequential split (unseen objects)", {"split": "object"}, {"split": "sequential"}),
    ],
}
GAIN_SPECS["splits_cv"] = GAIN_SPECS["splits"]
GAIN_SPECS["grasp_assignment"] = [
    GainSpec("assign nearest − random", {"assign": "nearest"}, {"assign": "random"}),
    GainSpec("5 hypotheses − 1 (top-1)", {"hypotheses": 5}, {"hypotheses": 1}),
    GainSpec("angle sincos2 − sincos", {"angle": "sincos2"}, {"angle": "sincos"}),
]
#: for sweeps of other experiments (or none): one gain per known two-valued factor that varies
DEFAULT_GAINS = [
    GainSpec("output normalisation (true − false)", {"output_norm": True}, {"output_norm": False}),
    GainSpec("angle sincos2 − sincos", {"angle": "sincos2"}, {"angle": "sincos"}),
    GainSpec("GT-centred − image-centred crop", {"crop_center": "gt"}, {"crop_center": "image"}),
    GainSpec("depth=blue − depth=none (RGB)", {"depth": "blue"}, {"depth": "none"}),
    GainSpec("augmentation rotate_zoom − none", {"augmentation": "rotate_zoom"}, {"augmentation": "none"}),
    GainSpec("BatchNorm statistics train − eval", {"bn": "train"}, {"bn": "eval"}),
    GainSpec("pool spatial − native", {"pool": "spatial"}, {"pool": "native"}),
]


@dataclass
class Gain:
    group: str
    label: str
    stratum: str
    a: Row
    b: Row
    mean: float                    # percentage points
    std: float
    n: int
    paired: bool
    paper: str


def gain_between(a: Row, b: Row, metric: str = "val/acc") -> tuple[float, float, int, bool] | None:
    """``a − b`` in points: paired by (seed, fold) where both have a result, else the means' difference."""
    va = {j.replicate: j.value(metric) for j in a.jobs if j.value(metric) is not None}
    vb = {j.replicate: j.value(metric) for j in b.jobs if j.value(metric) is not None}
    common = [r for r in va if r in vb]
    if common:
        diffs = [100.0 * (va[r] - vb[r]) for r in common]
        return (statistics.fmean(diffs), statistics.stdev(diffs) if len(diffs) > 1 else math.nan,
                len(diffs), True)
    if va and vb:
        sa, sb = stats(list(va.values())), stats(list(vb.values()))
        var = sum((s["std"] if math.isfinite(s["std"]) else 0.0) ** 2 for s in (sa, sb))
        return 100.0 * (sa["mean"] - sb["mean"]), 100.0 * math.sqrt(var), min(len(va), len(vb)), False
    return None


def compute_gains(group: Group) -> list[Gain]:
    """Every gain of the group's experiment (:data:`GAIN_SPECS`, else :data:`DEFAULT_GAINS`) that its
    rows measure: one per stratum (the other axes' values, and the crop protocol) with one A and one B row."""
    specs = GAIN_SPECS.get(group.name, DEFAULT_GAINS)
    out: list[Gain] = []
    for spec in specs:
        factors = set(spec.a) | set(spec.b)
        strata: dict[tuple, list[Row]] = {}
        for row in group.rows:
            parts = [(a, v) for a, v in row.key.items() if setting_of(a) not in factors]
            if "crop_center" not in factors and not {"view.crop_center", "data.crop_center"} & set(row.key):
                parts.append(("crop", row.crop_center))
            strata.setdefault(tuple(parts), []).append(row)
        for stratum, rows in strata.items():
            ra = [r for r in rows if matches(r.settings, spec.a)]
            rb = [r for r in rows if matches(r.settings, spec.b)]
            if len(ra) != 1 or len(rb) != 1 or ra[0] is rb[0]:
                continue
            g = gain_between(ra[0], rb[0])
            if g is None:
                continue
            label = ", ".join(f"{k}={v}" for k, v in stratum if k != "crop")
            crop = dict(stratum).get("crop")
            if crop is not None and len({r.crop_center for r in group.rows}) > 1:
                label = ", ".join(x for x in (label, f"crop {crop}") if x)
            out.append(Gain(group.name, spec.label, label or "—", ra[0], rb[0], *g, spec.paper))
    return out
