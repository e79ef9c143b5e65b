"""Sweep reports: ``python -m src.report SWEEP_DIR [--out DIR]``.

Reads every job of a sweep (a folder under ``SWEEP_DIR`` holding a
``metrics.json`` or a ``.hydra/overrides.yaml``) and writes, into ``--out``
(default: ``SWEEP_DIR``):

* ``report.md``: one table per experiment (jobs grouped by their
  ``experiment_name``), one row per configuration (the swept axes, pooled over
  seeds and cross-validation folds), with the final validation accuracy's
  mean, std, min and max, the best epoch's accuracy, wall time and status;
  the paper's figures beside ours where it gives them; gain rows for the
  ablations (paired by seed); the crop protocol of every accuracy; the
  command, date, git commit and data set behind it; every failed job with
  its error.
* ``report.csv`` (the configuration rows) and ``gains.csv`` (the gain rows),
  machine readable; accuracies there are fractions in [0, 1], gains in
  percentage points.
* ``plots/acc_<experiment>.png`` (accuracy per configuration: mean, ± std,
  min–max, every job, the paper's range) and ``plots/curves_<experiment>.png``
  (the validation accuracy of every job per epoch), linked from the markdown.

Every file is written atomically (a temporary file, then a rename), plots
first and ``report.md`` last, so a reader never sees half a report.

:class:`ReportCallback` writes the report into the sweep folder when a Hydra
multirun ends (registered in ``conf/hydra/default.yaml``); it logs and never
raises, so a report problem cannot fail a sweep. Importing this module is
cheap (matplotlib is imported only to draw), because Hydra instantiates the
callback for every run.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import logging
import math
import os
import re
import shlex
import statistics
import subprocess
import sys
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, Iterable, Sequence

from hydra.experimental.callback import Callback

from .utils import atomic_write_bytes, atomic_write_text

log = logging.getLogger("src.report")

REPO = Path(__file__).resolve().parents[1]

# --------------------------------------------------------------------------- the paper's figures

#: Table II: min, mean, max accuracy (%) per pre-trained backbone
PAPER_TABLE2 = {"alexnet": (79.6, 84.5, 88.7), "vgg19_bn": (78.9, 82.4, 86.7), "resnet50": (52.8, 54.6, 56.9)}
PAPER_TABLE2_NAMES = {"alexnet": "AlexNet", "vgg19_bn": "VGG19-BN", "resnet50": "ResNet50"}
#: Table III: detection accuracy (%) of the baselines and of the paper
PAPER_TABLE3 = [("Jiang et al.", 60.5), ("Lenz et al.", 73.9), ("Redmon et al.", 84.4),
                ("Kumra et al.", 84.76), ("Wang et al.", 85.3), ("Hosseini et al. (improved method, the paper)", 88.7)]
#: the settings of the paper's pipeline (any Table II backbone, either crop protocol)
PAPER_PIPELINE = {"depth": "blue", "output_norm": True, "augmentation": "rotate_zoom", "angle": "sincos",
                  "out_activation": "tanh", "bn": "eval", "pool": "native", "freeze": True,
                  "split": "sequential", "folds": 1}
#: experiment=improved: the paper's pipeline with the doubled-angle encoding
IMPROVED_PIPELINE = {**PAPER_PIPELINE, "angle": "sincos2"}
#: the paper's training protocol (Table I); a row that departs from it says so
PAPER_PROTOCOL = {"pretrained": True, "max_epochs": 25, "batch_size": 128, "batches_per_epoch": 100,
                  "lr": 5e-4}

CROP_LABELS = {"gt": "GT-centred crop (literature, optimistic)", "image": "image-centred crop (no labels)",
               "depth": "depth-found object-centred crop (no labels)", "point": "given-point crop (no labels)"}

EXPERIMENT_NOTES = {
    "paper": "The paper's protocol, one configuration.",
    "paper_backbones": "Table II: the paper's pipeline with each frozen ImageNet backbone.",
    "paper_ablation": "The paper's three improvements (depth in blue, Eq. 6 output normalisation, "
                      "rotate/zoom augmentation) on and off; the paper claims +4.3 points for all three.",
    "depth_placement": "Where depth goes: replacing the blue (paper), red or green channel, RGB only, "
                       "depth only, or a fourth channel.",
    "fair_ablation": "Output normalisation with a linear (identity) output layer: is Eq. 6 a gain in itself, "
                     "or only the cure for a Tanh output that cannot reach pixel targets?",
    "angle_encoding": "The paper's (sin t, cos t) against (sin 2t, cos 2t), continuous over the half turn.",
    "resnet_gap": "Why the paper's ResNet50 is weak: BatchNorm statistics (eval/train) and pooling "
                  "(native global pool vs a 4x4 spatial grid), against VGG19-BN.",
    "crop_protocol": "The literature's GT-centred crop against a label-free image-centred one, for the "
                     "paper's pipeline (angle=sincos) and the improved one (angle=sincos2).",
    "improved": "The recommended configuration: the paper's pipeline with angle=sincos2.",
    "splits": "Sequential (paper), image-wise and object-wise splits.",
    "splits_cv": "5-fold cross-validation per split kind; folds are pooled like seeds.",
}


@dataclass(frozen=True)
class GainSpec:
    """``A − B`` in percentage points: rows matching ``a`` against rows matching ``b``,
    within each combination of the other axes."""
    label: str
    a: dict
    b: dict
    paper: str = ""


_FULL = {"depth": "blue", "output_norm": True, "augmentation": "rotate_zoom"}
GAIN_SPECS: dict[str, list[GainSpec]] = {
    "paper_ablation": [
        GainSpec("full pipeline − baseline (all three improvements removed)", _FULL,
                 {"depth": "none", "output_norm": False, "augmentation": "none"}, "+4.3"),
        GainSpec("depth in blue (full − depth=none)", _FULL, {**_FULL, "depth": "none"}, "+5 to +6"),
        GainSpec("output normalisation (full − output_norm=false)", _FULL, {**_FULL, "output_norm": False},
                 "> +30"),
        GainSpec("augmentation (full − augmentation=none)", _FULL, {**_FULL, "augmentation": "none"}),
        GainSpec("zoom on top of rotation (full − augmentation=rotate)", _FULL, {**_FULL, "augmentation": "rotate"}),
        GainSpec("rotation on top of zoom (full − augmentation=zoom)", _FULL, {**_FULL, "augmentation": "zoom"}),
    ],
    "paper_backbones": [
        GainSpec("AlexNet − VGG19-BN", {"backbone": "alexnet"}, {"backbone": "vgg19_bn"}, "+2.1 (means)"),
        GainSpec("AlexNet − ResNet50", {"backbone": "alexnet"}, {"backbone": "resnet50"}, "+29.9 (means)"),
    ],
    "depth_placement": [
        GainSpec(f"depth={d} − depth=none (RGB)", {"depth": d}, {"depth": "none"}, "+5 to +6" if d == "blue" else "")
        for d in ("blue", "red", "green", "only", "rgbd4")
    ],
    "fair_ablation": [
        GainSpec("output normalisation, identity output (true − false)", {"output_norm": True},
                 {"output_norm": False}, "> +30 (with Tanh)"),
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
#: experiments whose rows the summary compares (preferred source of the paper's row first)
PAPER_ROW_PREFERENCE = ("paper_backbones", "paper", "paper_ablation", "angle_encoding", "crop_protocol",
                        "depth_placement", "splits", "resnet_gap")

# --------------------------------------------------------------------------- config keys

#: a job's settings (the names of ``metrics.json`` config) -> their path in ``.hydra/config.yaml``
SETTING_PATHS = {
    "experiment": "experiment_name", "backbone": "backbone.name", "pretrained": "backbone.pretrained",
    "freeze": "backbone.freeze", "bn": "backbone.bn", "pool": "backbone.pool", "depth": "depth.placement",
    "augmentation": "augmentation.name", "output_norm": "output_norm", "angle": "angle",
    "out_activation": "model.head.out_activation", "seed": "seed", "split": "data.split",
    "fold": "data.fold", "folds": "data.folds", "crop_center": "data.crop_center",
    "eval_augment": "eval.augment", "lr": "optimizer.lr", "max_epochs": "trainer.max_epochs",
    "batch_size": "data.batch_size", "batches_per_epoch": "data.batches_per_epoch",
}
#: an override key -> the setting it changes (config groups and their dotted paths)
_AXIS_SETTING = {path: name for name, path in SETTING_PATHS.items()}
_AXIS_SETTING.update({"backbone": "backbone", "depth": "depth", "augmentation": "augmentation",
                      "experiment": "experiment"})
#: settings whose values are replicates, pooled within a row
REPLICATE_SETTINGS = ("seed", "fold")


def setting_of(axis: str) -> str:
    return _AXIS_SETTING.get(axis, axis)


# --------------------------------------------------------------------------- reading jobs

@dataclass
class Job:
    path: Path
    num: int | None
    overrides: dict[str, str]
    settings: dict[str, Any]
    status: str                      # completed | failed | interrupted | missing
    error: str | None = None
    metrics: dict[str, float] = field(default_factory=dict)
    history: list[dict] = field(default_factory=list)
    wall_time_s: float | None = None
    best_epoch: int | None = None
    data: dict | None = None
    mtime: float | None = None

    @property
    def ok(self) -> bool:
        return self.status == "completed"

    @property
    def experiment(self) -> str | None:
        return self.settings.get("experiment") or self.overrides.get("experiment") or None

    def value(self, metric: str) -> float | None:
        v = self.metrics.get(metric)
        return float(v) if self.ok and isinstance(v, (int, float)) and math.isfinite(v) else None

    @property
    def replicate(self) -> tuple:
        return tuple(self.settings.get(k) for k in REPLICATE_SETTINGS)


def _norm_value(v: str) -> str:
    low = v.strip().lower()
    return low if low in ("true", "false", "null", "none") else v.strip()


def parse_overrides(lines: Iterable[str]) -> dict[str, str]:
    """``["a=1", "+b=x", "~c"]`` -> ``{"a": "1", "b": "x", "c": "~"}`` (first ``=`` splits)."""
    out: dict[str, str] = {}
    for line in lines:
        line = str(line).strip()
        if not line:
            continue
        if line.startswith("~"):
            out[line[1:].split("=", 1)[0]] = "~"
            continue
        key, _, value = line.lstrip("+").partition("=")
        out[key.strip()] = _norm_value(value)
    return out


def _yaml_load(path: Path) -> Any:
    import yaml

    with open(path, encoding="utf-8") as fh:
        return yaml.safe_load(fh)


def _select(d: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        if not isinstance(d, dict) or part not in d:
            return None
        d = d[part]
    return d


def _job_num(name: str) -> int | None:
    m = re.match(r"^(\d+)(?:_|$)", name)
    return int(m.group(1)) if m else None


def _last_log_error(job_dir: Path) -> str | None:
    for log_file in sorted(job_dir.glob("*.log")):
        try:
            lines = log_file.read_text(errors="replace").splitlines()
        except OSError:
            continue
        errors = [ln for ln in lines if "ERROR" in ln or "Error" in ln]
        if errors:
            return errors[-1].strip()[-500:]
    return None


def load_job(job_dir: Path) -> Job:
    job_dir = Path(job_dir)
    overrides: dict[str, str] = {}
    settings: dict[str, Any] = {}
    ov_file = job_dir / ".hydra" / "overrides.yaml"
    if ov_file.is_file():
        try:
            overrides = parse_overrides(_yaml_load(ov_file) or [])
        except Exception as exc:  # noqa: BLE001 - a broken file is reported, not fatal
            log.warning("cannot read %s: %s", ov_file, exc)
    cfg_file = job_dir / ".hydra" / "config.yaml"
    if cfg_file.is_file():
        try:
            cfg = _yaml_load(cfg_file) or {}
            for name, path in SETTING_PATHS.items():
                v = _select(cfg, path)
                if v is not None and not (isinstance(v, str) and v.startswith("${")):
                    settings[name] = v
        except Exception as exc:  # noqa: BLE001
            log.warning("cannot read %s: %s", cfg_file, exc)
    job = Job(path=job_dir, num=_job_num(job_dir.name), overrides=overrides, settings=settings,
              status="missing")
    mfile = job_dir / "metrics.json"
    if not mfile.is_file():
        err = _last_log_error(job_dir)
        job.error = "no metrics.json: the job is still running, was killed, or crashed before training" + (
            f"; last error in its log: {err}" if err else "")
        return job
    try:
        record = json.loads(mfile.read_text())
    except (OSError, ValueError) as exc:
        job.status, job.error = "failed", f"unreadable metrics.json: {exc}"
        return job
    job.mtime = mfile.stat().st_mtime
    job.status = str(record.get("status", "failed"))
    job.error = record.get("error")
    if job.status not in ("completed",) and not job.error:
        job.error = f"status {job.status}"
    job.settings.update({k: v for k, v in (record.get("config") or {}).items() if v is not None})
    job.metrics = {k: v for k, v in (record.get("metrics") or {}).items() if isinstance(v, (int, float))}
    job.history = list(record.get("history") or [])
    job.wall_time_s = record.get("wall_time_s")
    job.best_epoch = record.get("best_epoch")
    job.data = record.get("data")
    if record.get("git_commit"):
        job.settings["git_commit"] = record["git_commit"]
    return job


def find_jobs(root: Path) -> list[Job]:
    """Every job folder under ``root`` (``root`` itself when it is one), in sweep order."""
    root = Path(root)
    found: list[Path] = []
    for dirpath, dirnames, filenames in os.walk(root):
        d = Path(dirpath)
        if "metrics.json" in filenames or (d / ".hydra" / "overrides.yaml").is_file():
            found.append(d)
            dirnames[:] = []          # a job's subfolders (checkpoints, tensorboard) are not jobs
            continue
        dirnames[:] = sorted(x for x in dirnames if x not in ("plots", ".submitit", "__pycache__"))
    jobs = [load_job(d) for d in found]
    jobs.sort(key=lambda j: (str(j.path.parent), j.num if j.num is not None else 1 << 30, j.path.name))
    return jobs


# --------------------------------------------------------------------------- grouping and statistics

def _stats(values: Sequence[float]) -> dict[str, float]:
    n = len(values)
    if not n:
        return {"n": 0, "mean": math.nan, "std": math.nan, "min": math.nan, "max": math.nan}
    return {"n": n, "mean": statistics.fmean(values), "std": statistics.stdev(values) if n > 1 else math.nan,
            "min": min(values), "max": max(values)}


@dataclass
class Row:
    group: str
    key: dict[str, str]            # axis -> value
    crop_center: str
    jobs: list[Job]

    @property
    def ok_jobs(self) -> list[Job]:
        return [j for j in self.jobs if j.ok]

    @property
    def settings(self) -> dict[str, Any]:
        """Settings on which every job of the row agrees (crashed jobs without any count as agreeing)."""
        known = [j.settings for j in self.ok_jobs if j.settings] or [j.settings for j in self.jobs if j.settings]
        if not known:
            return {}
        common = dict(known[0])
        for s in known[1:]:
            common = {k: v for k, v in common.items() if k in s and s[k] == v}
        return common

    def stats(self, metric: str) -> dict[str, float]:
        return _stats([v for v in (j.value(metric) for j in self.jobs) if v is not None])

    def label(self, axes: Sequence[str]) -> str:
        return ", ".join(f"{a}={self.key.get(a, '')}" for a in axes) if axes else self.group

    def short_label(self, axes: Sequence[str]) -> str:
        return " / ".join(self.key.get(a, "") or "default" for a in axes) if axes else self.group

    @property
    def status(self) -> str:
        ok = len(self.ok_jobs)
        failed = sum(j.status in ("failed", "interrupted") for j in self.jobs)
        missing = sum(j.status == "missing" for j in self.jobs)
        s = f"{ok}/{len(self.jobs)} ok"
        if failed:
            s += f", {failed} failed"
        if missing:
            s += f", {missing} no result"
        return s

    @property
    def replicates(self) -> str:
        seeds = sorted({j.settings.get("seed") for j in self.jobs if j.settings.get("seed") is not None})
        folds = sorted({j.settings.get("fold") for j in self.jobs if j.settings.get("fold") is not None})
        s = ";".join(str(x) for x in seeds)
        if len(folds) > 1:
            s += " | folds " + ";".join(str(x) for x in folds)
        return s

    def mean_of(self, attr: str) -> float:
        vals = [float(getattr(j, attr)) for j in self.ok_jobs if isinstance(getattr(j, attr), (int, float))]
        return statistics.fmean(vals) if vals else math.nan


def matches(settings: dict, spec: dict) -> bool:
    return all(k in settings and settings[k] == v for k, v in spec.items())


def paper_figures(row: Row) -> tuple[float, float, float] | None:
    s = row.settings
    if matches(s, PAPER_PIPELINE) and s.get("backbone") in PAPER_TABLE2:
        return PAPER_TABLE2[s["backbone"]]
    return None


@dataclass
class Group:
    name: str                      # the experiment, or "sweep"
    jobs: list[Job]
    axes: list[str]
    fixed: dict[str, str]
    rows: list[Row]

    @property
    def title(self) -> str:
        return self.name

    @property
    def slug(self) -> str:
        return re.sub(r"[^A-Za-z0-9_.-]+", "_", self.name).strip("_") or "sweep"


def build_groups(jobs: Sequence[Job], root: Path | None = None) -> list[Group]:
    """One group per experiment; jobs without one form a group per sweep folder."""
    by_name: dict[str, list[Job]] = {}
    for j in jobs:
        name = j.experiment
        if not name:
            rel = os.path.relpath(j.path.parent, root) if root is not None else "."
            name = "sweep" if rel in (".", "..") or rel.startswith("..") else f"sweep {Path(rel).as_posix()}"
        by_name.setdefault(name, []).append(j)
    groups = []
    for name, gjobs in by_name.items():
        keys: list[str] = []
        for j in gjobs:
            keys += [k for k in j.overrides if k not in keys]
        varying, fixed = [], {}
        for k in keys:
            vals = {j.overrides.get(k, "") for j in gjobs}
            if setting_of(k) in REPLICATE_SETTINGS or setting_of(k) == "experiment":
                continue
            if len(vals) > 1:
                varying.append(k)
            else:
                fixed[k] = next(iter(vals))
        rows: dict[tuple, Row] = {}
        unknown = []
        for j in gjobs:
            key = {a: j.overrides.get(a, "") for a in varying}
            crop = j.settings.get("crop_center", j.overrides.get("data.crop_center"))
            if crop is None:          # a job that crashed before writing anything: placed below
                unknown.append((j, key))
                continue
            rk = (tuple(key.items()), str(crop))
            if rk not in rows:
                rows[rk] = Row(group=name, key=key, crop_center=str(crop), jobs=[])
            rows[rk].jobs.append(j)
        for j, key in unknown:        # into its configuration's row when there is exactly one
            same = [r for (k, _), r in rows.items() if k == tuple(key.items())]
            if len(same) == 1:
                same[0].jobs.append(j)
            else:
                rows.setdefault((tuple(key.items()), "?"), Row(group=name, key=key, crop_center="?",
                                                              jobs=[])).jobs.append(j)
        order = {id(j): i for i, j in enumerate(gjobs)}
        for r in rows.values():
            r.jobs.sort(key=lambda j: order[id(j)])
        groups.append(Group(name=name, jobs=gjobs, axes=varying, fixed=fixed, rows=list(rows.values())))
    return groups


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
        sa, sb = _stats(list(va.values())), _stats(list(vb.values()))
        var = sum((s["std"] if math.isfinite(s["std"]) else 0.0) ** 2 for s in (sa, sb))
        return 100.0 * (sa["mean"] - sb["mean"]), 100.0 * math.sqrt(var), min(len(va), len(vb)), False
    return None


def compute_gains(group: Group) -> list[Gain]:
    specs = GAIN_SPECS.get(group.name, DEFAULT_GAINS)
    out: list[Gain] = []
    for spec in specs:
        factors = set(spec.a) | set(spec.b)
        strata: dict[tuple, list[Row]] = {}
        for row in group.rows:
            parts = [(a, v) for a, v in row.key.items() if setting_of(a) not in factors]
            if "crop_center" not in factors and "data.crop_center" not in row.key:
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


# --------------------------------------------------------------------------- formatting

def pct(v: float | None) -> str:
    return "–" if v is None or not math.isfinite(v) else f"{100.0 * v:.1f}"


def pts(v: float | None, signed: bool = True) -> str:
    if v is None or not math.isfinite(v):
        return "–"
    return f"{v:+.1f}" if signed else f"{v:.1f}"


def duration(s: float | None) -> str:
    if s is None or not math.isfinite(s):
        return "–"
    if s < 120:
        return f"{s:.1f} s"
    if s < 7200:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.2f} h"


def md_cell(v: Any) -> str:
    return str(v).replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ").strip()


def md_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    lines = ["| " + " | ".join(md_cell(h) for h in header) + " |",
             "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(md_cell(c) for c in r) + " |" for r in rows]
    return lines


def _job_link(job: Job, out: Path) -> str:
    """``[#3](<3_.../metrics.json>)``: the job number linked to its folder, relative to the report."""
    name = f"#{job.num}" if job.num is not None else job.path.name
    try:
        rel = os.path.relpath(job.path, out)
    except ValueError:
        rel = str(job.path)
    return f"[{name}](<{Path(rel).as_posix()}>)"


def crop_label(crop: str) -> str:
    return CROP_LABELS.get(crop, f"crop_center={crop}")


def data_description(jobs: Sequence[Job]) -> list[str]:
    """One line per distinct data set behind ``jobs``: name/source, root, image counts."""
    seen: dict[tuple, int] = {}
    for j in jobs:
        if not j.data:
            continue
        imgs = j.data.get("images") or {}
        key = (j.data.get("source"), j.data.get("root"), j.data.get("split"),
               tuple(sorted(((k, int(v)) for k, v in imgs.items()),
                            key=lambda kv: (("train", "val", "test") + (kv[0],)).index(kv[0]))))
        seen[key] = seen.get(key, 0) + 1
    by_set: dict[tuple, list[tuple]] = {}
    for (source, root, split, imgs), n in seen.items():
        by_set.setdefault((source, root), []).append((split, imgs, n))
    lines = []
    for (source, root), parts in by_set.items():
        synthetic = bool(root) and (Path(root) / "synthetic.json").is_file()
        name = "synthetic tabletop scenes in Cornell's format (NOT the Cornell data set)" if synthetic else (
            "Cornell Grasp Dataset" if source == "cornell" else str(source))
        total = max(sum(c for _, c in imgs) for _, imgs, _ in parts)
        splits = "; ".join((f"{split} split: " if split else "") + ", ".join(f"{k} {c}" for k, c in imgs)
                           + f" ({n} jobs)" for split, imgs, n in parts)
        lines.append(f"{name} (source `{source}`), root `{root}`, {total} images ({splits})")
    return lines


def is_synthetic(jobs: Sequence[Job]) -> bool:
    return any(j.data and j.data.get("root") and (Path(j.data["root"]) / "synthetic.json").is_file()
               for j in jobs)


def deviations(settings: dict) -> list[str]:
    out = []
    for k, v in PAPER_PROTOCOL.items():
        if k in settings and settings[k] != v:
            out.append(f"{k}={settings[k]} (paper: {v})")
    if settings.get("eval_augment") is False:
        out.append("validation on the un-augmented view (the paper validated on augmented views: "
                   "eval.augment=true)")
    return out


# --------------------------------------------------------------------------- provenance

def git_commit(cwd: Path = REPO) -> str:
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True,
                             timeout=10)
        if sha.returncode != 0:
            return "unknown (not a git checkout)"
        dirty = subprocess.run(["git", "--no-optional-locks", "status", "--porcelain", "--untracked-files=no"],
                               cwd=cwd, capture_output=True, text=True, timeout=10)
        suffix = " with uncommitted changes" if dirty.returncode == 0 and dirty.stdout.strip() else ""
        return sha.stdout.strip() + suffix
    except (OSError, subprocess.SubprocessError):
        return "unknown (git not available)"


def sweep_command(hydra_overrides: Sequence[str], task_overrides: Sequence[str]) -> str:
    hydra_ov = [o for o in hydra_overrides if not o.startswith("hydra.mode=")]
    return " ".join(["python -m src.train -m", *(shlex.quote(str(o)) for o in [*hydra_ov, *task_overrides])])


def sweep_commands(root: Path) -> list[str]:
    """The commands that made the sweeps under ``root``, from their ``multirun.yaml``."""
    out = []
    paths = [root / "multirun.yaml"] if (root / "multirun.yaml").is_file() else sorted(root.glob("*/multirun.yaml")) + \
        sorted(root.glob("*/*/multirun.yaml"))
    for p in paths:
        try:
            ov = (_yaml_load(p) or {}).get("hydra", {}).get("overrides", {})
            cmd = sweep_command(ov.get("hydra") or [], ov.get("task") or [])
        except Exception:  # noqa: BLE001
            continue
        if cmd not in out:
            out.append(cmd)
    return out


# --------------------------------------------------------------------------- plots

_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
            "#bcbd22", "#17becf", "#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173", "#3182bd"]


def _colour(i: int) -> str:
    return _COLOURS[i % len(_COLOURS)]


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def plot_accuracy(group: Group) -> bytes:
    """Mean (dot), ± std (bar), min–max (whiskers), every job (small dots), the paper's range."""
    from matplotlib.figure import Figure

    rows = group.rows
    width = min(24.0, max(6.4, 1.6 + 0.62 * len(rows)))
    fig = Figure(figsize=(width, 4.8), layout="constrained")
    ax = fig.subplots()
    shown_paper = False
    for i, row in enumerate(rows):
        c = _colour(i)
        vals = [100.0 * v for v in (j.value("val/acc") for j in row.jobs) if v is not None]
        if not vals:
            ax.plot([i], [0], marker="x", color="#d62728", markersize=10, linestyle="none")
            continue
        s = _stats(vals)
        std = s["std"] if math.isfinite(s["std"]) else 0.0
        ax.bar(i, 2 * std, bottom=s["mean"] - std, width=0.42, color=c, alpha=0.3, edgecolor=c,
               label="± std" if i == 0 else None)
        ax.vlines(i, s["min"], s["max"], color=c, linewidth=1.5, label="min–max" if i == 0 else None)
        ax.hlines([s["min"], s["max"]], i - 0.12, i + 0.12, color=c, linewidth=1.5)
        ax.plot([i], [s["mean"]], marker="o", color=c, markersize=7, linestyle="none",
                label="mean" if i == 0 else None)
        jitter = [(k - (len(vals) - 1) / 2) * 0.05 for k in range(len(vals))]
        ax.scatter([i + 0.28 + x for x in jitter], vals, s=9, color="black", alpha=0.6, zorder=3,
                   label="jobs" if i == 0 else None)
        paper = paper_figures(row)
        if paper:
            lo, mean, hi = paper
            ax.errorbar([i - 0.3], [mean], yerr=[[mean - lo], [hi - mean]], fmt="D", color="#d62728",
                        capsize=3, markersize=5, label=None if shown_paper else "paper (Table II)")
            shown_paper = True
    ax.set_xticks(range(len(rows)))
    labels = [r.short_label(group.axes) for r in rows]
    labels = [x if len(x) <= 40 else x[:39] + "…" for x in labels]
    ax.set_xticklabels(labels, rotation=30 if len(rows) > 3 else 0,
                       ha="right" if len(rows) > 3 else "center", fontsize=8)
    ax.set_xlim(-0.7, len(rows) - 0.3)
    ax.set_ylim(0, 100)
    ax.set_ylabel("final validation accuracy (%)")
    xlabel = " / ".join(group.axes) if group.axes else "configuration"
    ax.set_xlabel(xlabel if len(xlabel) <= 120 else xlabel[:119] + "…")
    ax.grid(axis="y", alpha=0.3)
    crops = sorted({r.crop_center for r in rows})
    ax.set_title(f"{group.title}: accuracy per configuration ({'; '.join(crop_label(c) for c in crops)})",
                 fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="best")
    return _png(fig)


def plot_curves(group: Group) -> bytes:
    """Validation accuracy per epoch of every job, one colour per configuration."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, 4.8), layout="constrained")
    ax = fig.subplots()
    for i, row in enumerate(group.rows):
        labelled = False
        for j in row.jobs:
            pts_ = [(int(h["epoch"]) + 1, 100.0 * float(h["val/acc"])) for h in j.history
                    if isinstance(h.get("val/acc"), (int, float)) and "epoch" in h]
            if not pts_:
                continue
            xs, ys = zip(*pts_)
            ax.plot(xs, ys, color=_colour(i), alpha=0.75, linewidth=1.2, marker="." if len(xs) < 8 else None,
                    label=None if labelled or len(group.rows) > 16 else row.short_label(group.axes))
            labelled = True
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("epoch")
    ax.set_ylabel("validation accuracy (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.set_title(f"{group.title}: validation accuracy of every job", fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), title=" / ".join(group.axes) or None,
                  title_fontsize=7)
    return _png(fig)


# --------------------------------------------------------------------------- the report

CSV_HEAD = ["experiment", "configuration"]
CSV_TAIL = ["crop_center", "crop_protocol", "n", "n_ok", "n_failed", "replicates",
            "val_acc_mean", "val_acc_std", "val_acc_min", "val_acc_max", "val_acc_best_mean",
            "val_acc_constant_mean", "test_acc_mean", "test_acc_std", "test_acc_min", "test_acc_max",
            "best_epoch_mean", "wall_time_s_mean", "status", "paper_min", "paper_mean", "paper_max",
            "data_root", "data_images"]
GAIN_CSV = ["experiment", "gain", "stratum", "a", "b", "a_val_acc_mean", "b_val_acc_mean", "gain_pp_mean",
            "gain_pp_std", "n", "paired", "paper_claim_pp"]


def _num(v: float | None) -> str:
    return "" if v is None or (isinstance(v, float) and not math.isfinite(v)) else repr(float(v))


@dataclass
class Report:
    markdown: str
    csv: str
    gains_csv: str
    plots: dict[str, bytes]
    n_jobs: int
    n_failed: int


def _row_csv(group: Group, row: Row, all_axes: Sequence[str]) -> dict[str, Any]:
    acc, best, test = row.stats("val/acc"), row.stats("val/acc_best"), row.stats("test/acc")
    paper = paper_figures(row)
    data = next((j.data for j in row.jobs if j.data), None) or {}
    imgs = data.get("images") or {}
    d = {"experiment": group.name, "configuration": row.label(group.axes)}
    d.update({a: row.key.get(a, "") for a in all_axes})
    d.update({
        "crop_center": row.crop_center, "crop_protocol": crop_label(row.crop_center), "n": len(row.jobs),
        "n_ok": len(row.ok_jobs), "n_failed": len(row.jobs) - len(row.ok_jobs), "replicates": row.replicates,
        "val_acc_mean": _num(acc["mean"]), "val_acc_std": _num(acc["std"]), "val_acc_min": _num(acc["min"]),
        "val_acc_max": _num(acc["max"]), "val_acc_best_mean": _num(best["mean"]),
        "val_acc_constant_mean": _num(row.stats("val/acc_constant")["mean"]),
        "test_acc_mean": _num(test["mean"]), "test_acc_std": _num(test["std"]),
        "test_acc_min": _num(test["min"]), "test_acc_max": _num(test["max"]),
        "best_epoch_mean": _num(row.mean_of("best_epoch")), "wall_time_s_mean": _num(row.mean_of("wall_time_s")),
        "status": row.status,
        "paper_min": _num(round(paper[0] / 100, 6)) if paper else "",
        "paper_mean": _num(round(paper[1] / 100, 6)) if paper else "",
        "paper_max": _num(round(paper[2] / 100, 6)) if paper else "",
        "data_root": data.get("root", ""), "data_images": ";".join(f"{k}={v}" for k, v in imgs.items()),
    })
    return d


def _summary_section(groups: Sequence[Group]) -> list[str]:
    """The paper's pipeline and the improved one wherever a sweep measured them, beside Table II."""
    entries = []
    for g in groups:
        for r in g.rows:
            s = r.settings
            if g.name == "improved" or (matches(s, IMPROVED_PIPELINE) and s.get("backbone") == "alexnet"):
                entries.append(("improved (paper + angle=sincos2)", g, r))
            elif matches(s, PAPER_PIPELINE) and s.get("backbone") in PAPER_TABLE2:
                entries.append(("paper's pipeline", g, r))
    if not entries:
        return []
    lines = ["## Summary: the paper and ours", "",
             "The paper's pipeline and the improved one, wherever this sweep measured them, beside the "
             "paper's Table II (min / mean / max over its runs; the paper does not say over what). "
             "Ours: final validation accuracy over seeds.", ""]
    table = []
    for pipeline, g, r in entries:
        acc = r.stats("val/acc")
        backbone = r.settings.get("backbone", "?")
        paper = PAPER_TABLE2.get(backbone) if pipeline.startswith("paper") else None
        config = r.label(g.axes) if g.axes else "—"
        table.append([pipeline, backbone, g.name, config, crop_label(r.crop_center), len(r.ok_jobs),
                      pct(acc["mean"]), pct(acc["std"]), pct(acc["min"]), pct(acc["max"]),
                      " / ".join(f"{x:.1f}" for x in paper) if paper else "–"])
    lines += md_table(["pipeline", "backbone", "experiment", "row", "crop protocol", "n", "mean %", "std",
                       "min %", "max %", "paper min / mean / max %"], table)
    # improved − paper (AlexNet), same crop protocol, paired by seed
    gains = []
    for pipeline, g, r in entries:
        if not pipeline.startswith("improved") or r.settings.get("backbone") != "alexnet":
            continue
        candidates = [(e_g, e_r) for p, e_g, e_r in entries if p.startswith("paper")
                      and e_r.settings.get("backbone") == "alexnet" and e_r.crop_center == r.crop_center
                      and e_r.ok_jobs and matches(e_r.settings, {k: v for k, v in r.settings.items()
                                                                  if k in PAPER_PROTOCOL})]
        candidates.sort(key=lambda c: PAPER_ROW_PREFERENCE.index(c[0].name)
                        if c[0].name in PAPER_ROW_PREFERENCE else len(PAPER_ROW_PREFERENCE))
        if not candidates:
            continue
        pg, pr = candidates[0]
        res = gain_between(r, pr)
        if res:
            m, sd, n, paired = res
            gains.append([g.name + (f": {r.label(g.axes)}" if g.axes else ""),
                          pg.name + (f": {pr.label(pg.axes)}" if pg.axes else ""), crop_label(r.crop_center),
                          f"{pts(m)} ± {pts(sd, False)}", n, "by seed" if paired else "unpaired"])
    if gains:
        lines += ["", "Improved − paper's pipeline (AlexNet, same crop protocol and training protocol), "
                      "percentage points:", ""]
        lines += md_table(["improved", "paper's pipeline", "crop protocol", "gain (pp, mean ± std)", "n",
                           "pairing"], gains)
    return lines + [""]


def build_report(root: Path, out: Path, command: str | None = None, plots: bool = True,
                 sweep_cmd: str | None = None) -> Report:
    root, out = Path(root), Path(out)
    jobs = find_jobs(root)
    if not jobs:
        raise FileNotFoundError(f"no jobs under {root}: a job is a folder with metrics.json or .hydra/overrides.yaml")
    groups = build_groups(jobs, root)
    now = datetime.now().astimezone().isoformat(timespec="seconds")
    commits = sorted({j.settings["git_commit"] for j in jobs if j.settings.get("git_commit")})
    commit = ", ".join(commits) if commits else git_commit() + " (at report time)"
    mtimes = [j.mtime for j in jobs if j.mtime]
    n_failed = sum(not j.ok for j in jobs)
    L: list[str] = [f"# Sweep report: `{root.resolve()}`", ""]
    L += [f"* **Generated:** {now}" + (f" by `{command}`" if command else "")]
    cmds = sweep_commands(root) or ([sweep_cmd] if sweep_cmd else [])
    for cmd in cmds:
        L.append(f"* **Sweep command:** `{cmd}`")
    if mtimes:
        t0 = datetime.fromtimestamp(min(mtimes)).astimezone().isoformat(timespec="seconds")
        t1 = datetime.fromtimestamp(max(mtimes)).astimezone().isoformat(timespec="seconds")
        L.append(f"* **Jobs finished:** {t0} to {t1}")
    L.append(f"* **Git commit:** `{commit}`")
    L.append(f"* **Jobs:** {len(jobs)} ({len(jobs) - n_failed} completed, {n_failed} failed or without result)")
    for line in data_description(jobs):
        L.append(f"* **Data:** {line}")
    if is_synthetic(jobs):
        L += ["", "> **Synthetic data.** These numbers come from generated scenes, not from the Cornell Grasp "
                  "Dataset; they test the pipeline and are not comparable with the paper's figures. Run with "
                  "`data=cornell` (and `CORNELL_ROOT`) for Cornell numbers."]
    if any(j.settings.get("pretrained") is False for j in jobs):
        L += ["", "> **Random backbone weights** (`backbone.pretrained=false`) in some jobs: the paper uses "
                  "ImageNet weights."]
    L += ["", "Accuracy: the rectangle metric (Jaccard index > 0.25 with some ground truth and angle difference "
              "< 30°) on the validation split, in %. *n*: the row's jobs with a result (one per seed, and per "
              "cross-validation fold where `data.fold` is swept). *mean, std, min, max*: the final epoch's "
              "`val/acc` over them (std: the sample std, n − 1); *best epoch*: the mean of `val/acc_best` (the best epoch, selected on the validation "
              "split itself: optimistic); *fixed-grasp floor*: what one fixed grasp (the mean training target) "
              "scores on the same images, the accuracy a model gets without looking at its input. Crop protocols: **gt** = "
              f"{CROP_LABELS['gt']}, the crop around the mean of the ground-truth centres as in the literature, "
              f"which lets the labels place the input; **image** = {CROP_LABELS['image']}.", ""]
    L += _summary_section(groups)

    all_axes: list[str] = []
    for g in groups:
        all_axes += [a for a in g.axes if a not in all_axes]
    csv_rows, gain_rows, pngs = [], [], {}
    for g in groups:
        L += [f"## {g.title}", ""]
        if g.name in EXPERIMENT_NOTES:
            L += [EXPERIMENT_NOTES[g.name], ""]
        if g.fixed:
            L += ["Fixed overrides: `" + " ".join(shlex.quote(f"{k}={v}") for k, v in g.fixed.items()) + "`", ""]
        if len(groups) > 1:
            for line in data_description(g.jobs):
                L.append(f"Data: {line}")
            L.append("")
        has_test = any(j.value("test/acc") is not None for j in g.jobs)
        has_paper = any(paper_figures(r) for r in g.rows)
        has_floor = any(j.value("val/acc_constant") is not None for j in g.jobs)
        header = [*(g.axes or ["configuration"]), "crop protocol", "n", "mean %", "std", "min %", "max %",
                  "best epoch %"] + (["fixed-grasp floor %"] if has_floor else [])
        if has_test:
            header += ["test mean %", "test std", "test min %", "test max %"]
        if has_paper:
            header += ["paper min %", "paper mean %", "paper max %"]
        header += ["wall time", "status"]
        table = []
        for r in g.rows:
            acc, best = r.stats("val/acc"), r.stats("val/acc_best")
            cells = [*(r.key.get(a, "") or "(default)" for a in g.axes)] if g.axes else [g.name]
            cells += [crop_label(r.crop_center), len(r.ok_jobs), pct(acc["mean"]), pct(acc["std"]),
                      pct(acc["min"]), pct(acc["max"]), pct(best["mean"])]
            if has_floor:
                cells.append(pct(r.stats("val/acc_constant")["mean"]))
            if has_test:
                t = r.stats("test/acc")
                cells += [pct(t["mean"]), pct(t["std"]), pct(t["min"]), pct(t["max"])]
            if has_paper:
                p = paper_figures(r)
                cells += [f"{x:.1f}" for x in p] if p else ["", "", ""]
            cells += [duration(r.mean_of("wall_time_s")), r.status]
            table.append(cells)
            csv_rows.append(_row_csv(g, r, all_axes))
        L += md_table(header, table) + [""]
        common = {}
        if g.rows:
            rs = [r.settings for r in g.rows if r.settings]
            if rs:
                common = {k: v for k, v in rs[0].items() if all(s.get(k) == v for s in rs[1:])}
        dev = deviations(common)
        if dev:
            L += ["Departures from the paper's training protocol: " + "; ".join(dev) + ".", ""]
        gains = compute_gains(g)
        if gains:
            L += ["Gains, percentage points (A − B, mean ± std over seeds; paired by seed where both have it):", ""]
            L += md_table(["comparison", "within", "A mean %", "B mean %", "A − B (pp)", "n", "pairing",
                           "paper claims (pp)"],
                          [[x.label, x.stratum, pct(x.a.stats("val/acc")["mean"]), pct(x.b.stats("val/acc")["mean"]),
                            f"{pts(x.mean)} ± {pts(x.std, False)}", x.n, "by seed" if x.paired else "unpaired",
                            x.paper or "–"] for x in gains]) + [""]
            for x in gains:
                gain_rows.append({"experiment": g.name, "gain": x.label, "stratum": x.stratum,
                                  "a": x.a.label(g.axes), "b": x.b.label(g.axes),
                                  "a_val_acc_mean": _num(x.a.stats("val/acc")["mean"]),
                                  "b_val_acc_mean": _num(x.b.stats("val/acc")["mean"]),
                                  "gain_pp_mean": _num(x.mean), "gain_pp_std": _num(x.std), "n": x.n,
                                  "paired": x.paired, "paper_claim_pp": x.paper})
        if plots:
            try:
                pngs[f"plots/acc_{g.slug}.png"] = plot_accuracy(g)
                pngs[f"plots/curves_{g.slug}.png"] = plot_curves(g)
                L += [f"![accuracy per configuration, {g.title}](plots/acc_{g.slug}.png)", "",
                      f"![validation accuracy per epoch, {g.title}](plots/curves_{g.slug}.png)", ""]
            except ImportError as exc:
                L += [f"(plots skipped: {exc}; `pip install matplotlib`)", ""]
            except Exception as exc:  # noqa: BLE001 - a plot problem must not cost the tables
                log.warning("plots of %s failed: %s: %s", g.name, type(exc).__name__, exc)
                pngs.pop(f"plots/acc_{g.slug}.png", None)
                L += [f"(plots failed: {type(exc).__name__}: {exc})", ""]
        bad = [j for j in g.jobs if not j.ok]
        if bad:
            L += [f"Failed jobs ({len(bad)} of {len(g.jobs)}):", ""]
            L += md_table(["job", "status", "overrides", "error"],
                          [[_job_link(j, out), j.status,
                            " ".join(f"{k}={v}" for k, v in j.overrides.items() if k not in g.fixed),
                            (j.error or "")[:800]] for j in bad]) + [""]

    L += ["## Reference: Table III of the paper (detection accuracy on Cornell, as published)", "",
          "Published figures, each under its authors' own protocol (split, crop, metric details differ); "
          "references, not a controlled comparison. Our rows with the GT-centred crop are the closest to "
          "these protocols.", ""]
    L += md_table(["approach", "accuracy %"], [[a, f"{v:g}"] for a, v in PAPER_TABLE3]) + [""]

    fields = CSV_HEAD + all_axes + CSV_TAIL
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    w.writerows(csv_rows)
    gbuf = io.StringIO()
    gw = csv.DictWriter(gbuf, fieldnames=GAIN_CSV, lineterminator="\n")
    gw.writeheader()
    gw.writerows(gain_rows)
    return Report("\n".join(L).rstrip() + "\n", buf.getvalue(), gbuf.getvalue(), pngs, len(jobs), n_failed)


def write_report(root: str | os.PathLike, out: str | os.PathLike | None = None, command: str | None = None,
                 plots: bool = True, sweep_cmd: str | None = None) -> Path:
    """Build the report of the sweep under ``root`` and write it into ``out`` (default ``root``);
    returns the path of ``report.md``. Plots, then the CSVs, then ``report.md``, each atomically."""
    root = Path(root)
    out = Path(out) if out is not None else root
    rep = build_report(root, out, command=command, plots=plots, sweep_cmd=sweep_cmd)
    for rel, data in rep.plots.items():
        atomic_write_bytes(out / rel, data)
    atomic_write_text(out / "report.csv", rep.csv)
    atomic_write_text(out / "gains.csv", rep.gains_csv)
    atomic_write_text(out / "report.md", rep.markdown)
    return out / "report.md"


class ReportCallback(Callback):
    """Writes the report into the sweep folder when a multirun ends; never raises."""

    def __init__(self, enabled: bool = True, out: str | None = None, plots: bool = True):
        self.enabled, self.out, self.plots = bool(enabled), out, bool(plots)

    def on_multirun_end(self, config, **kwargs: Any) -> None:
        if not self.enabled:
            return
        try:
            from omegaconf import OmegaConf

            sweep_dir = Path(str(OmegaConf.select(config, "hydra.sweep.dir")))
            ov = OmegaConf.select(config, "hydra.overrides")
            ov = OmegaConf.to_container(ov, resolve=False) if ov is not None else {}
            cmd = sweep_command(ov.get("hydra") or [], ov.get("task") or []) if ov else None
            if not sweep_dir.is_dir():
                log.warning("no report: the sweep folder %s does not exist", sweep_dir)
                return
            path = write_report(sweep_dir, self.out, command="src.report.ReportCallback at the end of the sweep",
                                plots=self.plots, sweep_cmd=cmd)
            log.info("sweep report: %s", path)
        except Exception as exc:  # noqa: BLE001 - a report must never fail the sweep
            log.error("the sweep report could not be written: %s: %s", type(exc).__name__, exc, exc_info=True)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m src.report",
        description="Summarise a sweep: report.md (tables, gains, plots), report.csv and gains.csv, from every "
                    "job's metrics.json and .hydra/overrides.yaml under SWEEP_DIR.")
    p.add_argument("sweep_dir", metavar="SWEEP_DIR",
                   help="a sweep folder (outputs/multirun/<date>/<time>) or any folder above several")
    p.add_argument("--out", metavar="DIR", default=None, help="where to write the report (default: SWEEP_DIR)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    args = p.parse_args(argv)
    root = Path(args.sweep_dir)
    if not root.is_dir():
        print(f"error: {root} is not a folder", file=sys.stderr)
        return 2
    cmd = " ".join(["python -m src.report", *(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))])
    try:
        path = write_report(root, args.out, command=cmd, plots=not args.no_plots)
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"report: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
