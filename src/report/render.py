"""The report itself: ``report.md`` (markdown), ``report.csv`` and ``gains.csv`` of a sweep, built in
memory by :func:`build_report` and written by :func:`write_report`, plots first and ``report.md`` last,
each atomically."""

from __future__ import annotations

import csv
import io
import logging
import os
import shlex
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, Sequence

from . import columns as C
from .. import paper
from .gains import IMPROVED_PIPELINE, PAPER_ROW_PREFERENCE, compute_gains, gain_between, paper_figures
from ..models.dense_nets import NO_BACKBONE, list_dense_nets
from .plots import plot_accuracy, plot_curves
from .results import (Group, Job, Row, build_groups, current_command, find_jobs, matches, planned_jobs,
                      sweep_commands)
from .text import (CROP_LABELS, crop_label, data_description, duration, is_synthetic, job_link, md_table, num, pct,
                   pts)
from ..utils import atomic_write_many, git_commit

log = logging.getLogger(__name__)

EXPERIMENT_NOTES = {
    "paper": "The paper's protocol, one configuration.",
    "paper_backbones": "Table II: the paper's pipeline with each frozen ImageNet backbone.",
    "paper_ablation": "The paper's three improvements (depth in blue, Eq. 6 output normalisation, "
                      "rotate/zoom augmentation) on and off; the paper claims "
                      f"+{paper.IMPROVEMENTS_GAIN_PP:g} points for all three.",
    "depth_placement": "Where depth goes: replacing the blue (paper), red or green channel, RGB only, "
                       "depth only, or a fourth channel.",
    "fair_ablation": "Output normalisation with a linear (identity) output layer: is Eq. 6 a gain in itself, "
                     "or only the cure for a Tanh output that cannot reach pixel targets?",
    "angle_encoding": "The paper's (sin t, cos t) against (sin 2t, cos 2t), continuous over the half turn.",
    "resnet_gap": "Why the paper's ResNet50 is weak: BatchNorm statistics (eval/train) and pooling "
                  "(native global pool vs a 4x4 spatial grid), against VGG19-BN.",
    "crop_protocol": "The literature's GT-centred crop against a label-free image-centred one, for the "
                     "paper's pipeline (model.angle=sincos) and the improved one (model.angle=sincos2).",
    "improved": "The recommended configuration: the paper's pipeline with model.angle=sincos2.",
    "splits": "Sequential (paper), image-wise and object-wise splits.",
    "splits_cv": "5-fold cross-validation per split kind; folds are pooled like seeds.",
}

CSV_HEAD = ["experiment", "configuration"]
CSV_TAIL = ["crop_center", "crop_protocol", "n", "n_ok", "n_failed", "replicates",
            "val_acc_mean", "val_acc_std", "val_acc_min", "val_acc_max", "val_acc_best_mean",
            "val_acc_constant_mean", "test_acc_mean", "test_acc_std", "test_acc_min", "test_acc_max",
            "best_epoch_mean", "wall_time_s_mean", "status", "paper_min", "paper_mean", "paper_max",
            "data_root", "data_images"]
GAIN_CSV = ["experiment", "gain", "stratum", "a", "b", "a_val_acc_mean", "b_val_acc_mean", "gain_pp_mean",
            "gain_pp_std", "n", "paired", "paper_claim_pp"]


@dataclass
class Report:
    markdown: str
    csv: str
    gains_csv: str
    plots: dict[str, bytes]
    n_jobs: int
    n_failed: int


def deviations(settings: dict) -> list[str]:
    """How ``settings`` depart from the paper's training protocol (Table I), in words."""
    out = [f"{k}={settings[k]} (paper: {v})" for k, v in paper.TRAINING.items()
           if k in settings and settings[k] != v]
    if settings.get("eval_augment") is False:
        out.append("validation on the un-augmented view (the paper validated on augmented views: "
                   "eval.augment=true)")
    return out


def _row_csv(group: Group, row: Row, all_axes: Sequence[str], extra: Sequence[C.Column]) -> dict[str, Any]:
    acc, best, test = row.stats("val/acc"), row.stats("val/acc_best"), row.stats("test/acc")
    figures = paper_figures(row)
    data = next((j.data for j in row.jobs if j.data), None) or {}
    imgs = data.get("images") or {}
    d = {"experiment": group.name, "configuration": row.label(group.axes)}
    d.update({a: row.key.get(a, "") for a in all_axes})
    d.update({
        "crop_center": row.crop_center, "crop_protocol": crop_label(row.crop_center), "n": len(row.jobs),
        "n_ok": len(row.ok_jobs), "n_failed": len(row.jobs) - len(row.ok_jobs), "replicates": row.replicates,
        "val_acc_mean": num(acc["mean"]), "val_acc_std": num(acc["std"]), "val_acc_min": num(acc["min"]),
        "val_acc_max": num(acc["max"]), "val_acc_best_mean": num(best["mean"]),
        "val_acc_constant_mean": num(row.stats("val/acc_constant")["mean"]),
        "test_acc_mean": num(test["mean"]), "test_acc_std": num(test["std"]),
        "test_acc_min": num(test["min"]), "test_acc_max": num(test["max"]),
        "best_epoch_mean": num(row.mean_of("best_epoch")), "wall_time_s_mean": num(row.mean_of("wall_time_s")),
        "status": row.status,
        "paper_min": num(round(figures[0] / 100, 6)) if figures else "",
        "paper_mean": num(round(figures[1] / 100, 6)) if figures else "",
        "paper_max": num(round(figures[2] / 100, 6)) if figures else "",
        "data_root": data.get("root", ""), "data_images": ";".join(f"{k}={v}" for k, v in imgs.items()),
    })
    d.update({c.csv: num(c.mean(row)) for c in extra})
    return d


def _row_name(g: Group, r: Row) -> str:
    note = r.label(g.axes) if g.axes else r.recipe_note
    return g.name + (f": {note}" if note else "")


def _summary_section(groups: Sequence[Group]) -> list[str]:
    """The paper's pipeline and the improved one wherever a sweep measured them, beside Table II."""
    entries = []
    for g in groups:
        for r in g.rows:
            s = r.settings
            if g.name == "improved" or (matches(s, IMPROVED_PIPELINE) and s.get("backbone") == paper.BACKBONE):
                entries.append(("improved (paper + model.angle=sincos2)", g, r))
            elif matches(s, paper.PIPELINE) and s.get("backbone") in paper.TABLE2:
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
        figures = paper.TABLE2.get(backbone) if pipeline.startswith("paper") else None
        config = r.label(g.axes) if g.axes else (r.recipe_note or "—")
        table.append([pipeline, backbone, g.name, config, crop_label(r.crop_center), len(r.ok_jobs),
                      pct(acc["mean"]), pct(acc["std"]), pct(acc["min"]), pct(acc["max"]),
                      " / ".join(f"{x:.1f}" for x in figures) if figures else "–"])
    lines += md_table(["pipeline", "backbone", "experiment", "row", "crop protocol", "n", "mean %", "std",
                       "min %", "max %", "paper min / mean / max %"], table)
    # improved − paper (the paper's backbone), same crop protocol and training protocol, paired by seed
    gains = []
    for pipeline, g, r in entries:
        if not pipeline.startswith("improved") or r.settings.get("backbone") != paper.BACKBONE:
            continue
        protocol = {k: v for k, v in r.settings.items() if k in paper.TRAINING}
        candidates = [(e_g, e_r) for p, e_g, e_r in entries if p.startswith("paper")
                      and e_r.settings.get("backbone") == paper.BACKBONE and e_r.crop_center == r.crop_center
                      and e_r.ok_jobs and matches(e_r.settings, protocol)]
        candidates.sort(key=lambda c: PAPER_ROW_PREFERENCE.index(c[0].name)
                        if c[0].name in PAPER_ROW_PREFERENCE else len(PAPER_ROW_PREFERENCE))
        if not candidates:
            continue
        pg, pr = candidates[0]
        res = gain_between(r, pr)
        if res:
            m, sd, n, paired = res
            gains.append([_row_name(g, r), _row_name(pg, pr), crop_label(r.crop_center),
                          f"{pts(m)} ± {pts(sd, False)}", n, "by seed" if paired else "unpaired"])
    if gains:
        lines += ["", f"Improved − paper's pipeline ({paper.BACKBONE_NAMES[paper.BACKBONE]}, same crop protocol "
                      "and training protocol), percentage points:", ""]
        lines += md_table(["improved", "paper's pipeline", "crop protocol", "gain (pp, mean ± std)", "n",
                           "pairing"], gains)
    return lines + [""]


def _config_table(g: Group) -> list[str]:
    """The group's table: one line per row (configuration and crop protocol)."""
    extra = C.present(g.jobs)
    has_test = any(j.value("test/acc") is not None for j in g.jobs)
    has_paper = any(paper_figures(r) for r in g.rows)
    header = [*(g.axes or ["configuration"]), "crop protocol", "n", "mean %", "std", "min %", "max %"]
    header += [c.header for c in C.in_slot(extra, "accuracy")] + ["best epoch %"]
    header += [c.header for c in C.in_slot(extra, "floor")]
    if has_test:
        header += ["test mean %", "test std", "test min %", "test max %"]
    if has_paper:
        header += ["paper min %", "paper mean %", "paper max %"]
    header += [c.header for c in C.in_slot(extra, "cost")] + ["wall time"]
    header += [c.header for c in C.in_slot(extra, "latency")] + ["status"]

    def shown(slot: str, r: Row) -> list[str]:
        return [c.show(c.mean(r)) for c in C.in_slot(extra, slot)]

    table = []
    for r in g.rows:
        acc, best = r.stats("val/acc"), r.stats("val/acc_best")
        cells = [*(r.key.get(a, "") or "(default)" for a in g.axes)] if g.axes else [r.plain_label]
        cells += [crop_label(r.crop_center), len(r.ok_jobs), pct(acc["mean"]), pct(acc["std"]),
                  pct(acc["min"]), pct(acc["max"])]
        cells += shown("accuracy", r) + [pct(best["mean"])] + shown("floor", r)
        if has_test:
            t = r.stats("test/acc")
            cells += [pct(t["mean"]), pct(t["std"]), pct(t["min"]), pct(t["max"])]
        if has_paper:
            figures = paper_figures(r)
            cells += [f"{x:.1f}" for x in figures] if figures else ["", "", ""]
        cells += shown("cost", r) + [duration(r.mean_of("wall_time_s"))] + shown("latency", r) + [r.status]
        table.append(cells)
    return md_table(header, table) + [""]


def _gain_rows(g: Group, gains) -> tuple[list[str], list[dict]]:
    """The group's gains as markdown lines and as rows of ``gains.csv``."""
    if not gains:
        return [], []
    lines = ["Gains, percentage points (A − B, mean ± std over seeds; paired by seed where both have it):", ""]
    lines += md_table(["comparison", "within", "A mean %", "B mean %", "A − B (pp)", "n", "pairing",
                       "paper claims (pp)"],
                      [[x.label, x.stratum, pct(x.a.stats("val/acc")["mean"]), pct(x.b.stats("val/acc")["mean"]),
                        f"{pts(x.mean)} ± {pts(x.std, False)}", x.n, "by seed" if x.paired else "unpaired",
                        x.paper or "–"] for x in gains]) + [""]
    rows = [{"experiment": g.name, "gain": x.label, "stratum": x.stratum,
             "a": x.a.label(g.axes), "b": x.b.label(g.axes),
             "a_val_acc_mean": num(x.a.stats("val/acc")["mean"]),
             "b_val_acc_mean": num(x.b.stats("val/acc")["mean"]),
             "gain_pp_mean": num(x.mean), "gain_pp_std": num(x.std), "n": x.n,
             "paired": x.paired, "paper_claim_pp": x.paper} for x in gains]
    return lines, rows


def _plots(g: Group, pngs: dict[str, bytes]) -> list[str]:
    """Draws the group's plots into ``pngs``; the markdown that shows them, or why there are none."""
    acc, curves = f"plots/acc_{g.slug}.png", f"plots/curves_{g.slug}.png"
    try:
        pngs[acc] = plot_accuracy(g)
        pngs[curves] = plot_curves(g)
    except ImportError as exc:
        return [f"(plots skipped: {exc}; `pip install matplotlib`)", ""]
    except Exception as exc:  # noqa: BLE001 - a plot problem must not cost the tables
        log.warning("plots of %s failed: %s: %s", g.name, type(exc).__name__, exc)
        pngs.pop(acc, None)
        return [f"(plots failed: {type(exc).__name__}: {exc})", ""]
    return [f"![accuracy per configuration, {g.title}]({acc})", "",
            f"![validation accuracy per epoch, {g.title}]({curves})", ""]


def _group_section(g: Group, out: Path, several: bool, plots: bool, pngs: dict[str, bytes],
                   gain_rows: list[dict]) -> list[str]:
    L = [f"## {g.title}", ""]
    if g.name in EXPERIMENT_NOTES:
        L += [EXPERIMENT_NOTES[g.name], ""]
    if g.fixed:
        L += ["Fixed overrides: `" + " ".join(shlex.quote(f"{k}={v}") for k, v in g.fixed.items()) + "`", ""]
    if several:
        L += [f"Data: {line}" for line in data_description(g.jobs)] + [""]
    L += _config_table(g)
    rs = [r.settings for r in g.rows if r.settings]
    common = {k: v for k, v in rs[0].items() if all(s.get(k) == v for s in rs[1:])} if rs else {}
    dev = deviations(common)
    if dev:
        L += ["Departures from the paper's training protocol: " + "; ".join(dev) + ".", ""]
    lines, rows = _gain_rows(g, compute_gains(g))
    L += lines
    gain_rows += rows
    if plots:
        L += _plots(g, pngs)
    bad = [j for j in g.jobs if not j.ok]
    if bad:
        L += [f"Failed jobs ({len(bad)} of {len(g.jobs)}):", ""]
        L += md_table(["job", "status", "overrides", "error"],
                      [[job_link(j, out), j.status,
                        " ".join(f"{k}={v}" for k, v in j.overrides.items() if k not in g.fixed),
                        (j.error or "")[:800]] for j in bad]) + [""]
    return L


def _csv_text(fields: Sequence[str], rows: Sequence[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(fields), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def _stamp(t: float) -> str:
    return datetime.fromtimestamp(t).astimezone().isoformat(timespec="seconds")


def _preamble(root: Path, jobs: Sequence[Job], command: str | None, sweep_cmd: str | None) -> list[str]:
    """The report's opening: when, by what command, from which commit and data, and what the numbers mean."""
    now = datetime.now().astimezone().isoformat(timespec="seconds")
    commits = sorted({j.settings["git_commit"] for j in jobs if j.settings.get("git_commit")})
    if commits:
        commit = ", ".join(commits)
    else:
        here = git_commit()
        commit = f"{here} (at report time)" if here else "unknown"
    mtimes = [j.mtime for j in jobs if j.mtime]
    n_failed = sum(not j.ok for j in jobs)
    L: list[str] = [f"# Sweep report: `{root.resolve()}`", ""]
    L += [f"* **Generated:** {now}" + (f" by `{command}`" if command else "")]
    cmds = sweep_commands(root) or ([sweep_cmd] if sweep_cmd else [])
    for cmd in cmds:
        L.append(f"* **Sweep command:** `{cmd}`")
        today = current_command(cmd)
        if today:        # an old sweep: keys moved since (src/renamed.py)
            L.append(f"* **The same sweep with today's keys:** `{today}`")
    if mtimes:
        L.append(f"* **Jobs finished:** {_stamp(min(mtimes))} to {_stamp(max(mtimes))}")
    L.append(f"* **Git commit:** `{commit}`")
    planned = planned_jobs(root)
    never = max(0, planned - len(jobs)) if planned is not None else 0
    L.append(f"* **Jobs:** {len(jobs)} ({len(jobs) - n_failed} completed, {n_failed} failed or without result)"
             + (f"; {planned} planned, {never} never started (the sweep was stopped before them)" if never else ""))
    L += [f"* **Data:** {line}" for line in data_description(jobs)]
    if is_synthetic(jobs):
        L += ["", "> **Synthetic data.** These numbers come from generated scenes, not from the Cornell Grasp "
                  "Dataset; they test the pipeline and are not comparable with the paper's figures. Run with "
                  "`data=cornell` (and `CORNELL_ROOT`) for Cornell numbers."]
    unweighted = [j for j in jobs if j.settings.get("pretrained") is False and j.settings.get("backbone")]
    if unweighted:
        # a network trained from scratch has backbone none and its name in `net` (records written before
        # model/net= named it as the backbone)
        scratch = set(list_dense_nets())
        random_image = sorted({str(j.settings.get("backbone")) for j in unweighted
                               if j.settings.get("backbone") not in scratch | {NO_BACKBONE}})
        from_scratch = sorted({str(j.settings.get("net") if j.settings.get("backbone") == NO_BACKBONE
                                   else j.settings.get("backbone")) for j in unweighted
                               if j.settings.get("backbone") in scratch | {NO_BACKBONE}})
        if random_image:
            L += ["", f"> **Random backbone weights** (`backbone.pretrained=false`) for {', '.join(random_image)} "
                      "in some jobs: the paper uses ImageNet weights."]
        if from_scratch:
            L += ["", f"> **Trained from scratch by design:** {', '.join(from_scratch)} (dense networks with no "
                      "pretrained weights, as their papers train them)."]
    L += ["", "Accuracy: the rectangle metric (Jaccard index > 0.25 with some ground truth and angle difference "
              "< 30°) on the validation split, in %. *n*: the row's jobs with a result (one per seed, and per "
              "cross-validation fold where `data.fold` is swept). *mean, std, min, max*: the final epoch's "
              "`val/acc` over them (std: the sample std, n − 1); *best epoch*: the mean of `val/acc_best` (the best epoch, selected on the validation "
              "split itself: optimistic); *fixed-grasp floor*: what one fixed grasp (the mean training target) "
              "scores on the same images, the accuracy a model gets without looking at its input. Crop protocols: **gt** = "
              f"{CROP_LABELS['gt']}, the crop around the mean of the ground-truth centres as in the literature, "
              f"which lets the labels place the input; **image** = {CROP_LABELS['image']}.", ""]
    if any(c.source.startswith("val_labelfree/") for c in C.present(jobs)):
        L += ["*label-free*: the same checkpoint of a GT-centred job evaluated again with the image-centred "
              "crop, which no label places, and its fixed-grasp floor under that protocol.", ""]
    if any(c.source.startswith("val_gt/") for c in C.present(jobs)):
        L += ["*GT-centred*: the same checkpoint of a label-free job evaluated again with the literature's "
              "GT-centred crop (beside the literature's figures), and its fixed-grasp floor under that protocol.", ""]
    return L


def _anchors_section(jobs: Sequence[Job]) -> list[str]:
    """The field's published Cornell figures (GR-ConvNet's Table I style), beside real-data sweeps."""
    if is_synthetic(jobs):
        return []
    L = ["## Reference: the field on Cornell (as published)", "",
         f"Protocol of these figures: {paper.ANCHOR_PROTOCOL}. Our label-free rows place the crop by no "
         "label and are scored on the whole crop; their *GT-centred* columns are the closest to this protocol.",
         ""]
    L += md_table(["method", "venue", "input", "image-wise %", "object-wise %"],
                  [[m, v, i, f"{iw:g}", f"{ow:g}"] for m, v, i, iw, ow in paper.CORNELL_ANCHORS]) + [""]
    return L


def build_report(root: Path, out: Path, command: str | None = None, plots: bool = True,
                 sweep_cmd: str | None = None) -> Report:
    root, out = Path(root), Path(out)
    jobs = find_jobs(root)
    if not jobs:
        raise FileNotFoundError(f"no jobs under {root}: a job is a folder with metrics.json or .hydra/overrides.yaml")
    groups = build_groups(jobs, root)
    L = _preamble(root, jobs, command, sweep_cmd)
    L += _summary_section(groups)

    all_axes: list[str] = []
    for g in groups:
        all_axes += [a for a in g.axes if a not in all_axes]
    extra = [c for c in C.present(jobs) if c.csv not in CSV_TAIL]
    csv_rows, gain_rows, pngs = [], [], {}
    for g in groups:
        L += _group_section(g, out, len(groups) > 1, plots, pngs, gain_rows)
        csv_rows += [_row_csv(g, r, all_axes, extra) for r in g.rows]

    L += ["## Reference: Table III of the paper (detection accuracy on Cornell, as published)", "",
          "Published figures, each under its authors' own protocol (split, crop, metric details differ); "
          "references, not a controlled comparison. Our rows with the GT-centred crop are the closest to "
          "these protocols.", ""]
    L += md_table(["approach", "accuracy %"], [[a, f"{v:g}"] for a, v in paper.TABLE3]) + [""]
    L += _anchors_section(jobs)

    report_csv = _csv_text(CSV_HEAD + all_axes + CSV_TAIL + [c.csv for c in extra], csv_rows)
    return Report("\n".join(L).rstrip() + "\n", report_csv, _csv_text(GAIN_CSV, gain_rows), pngs, len(jobs),
                  sum(not j.ok for j in jobs))


def write_report(root: str | os.PathLike, out: str | os.PathLike | None = None, command: str | None = None,
                 plots: bool = True, sweep_cmd: str | None = None) -> Path:
    """Build the report of the sweep under ``root`` and write it into ``out`` (default ``root``);
    returns the path of ``report.md``. Every file is written atomically, all of them or none."""
    root = Path(root)
    out = Path(out) if out is not None else root
    rep = build_report(root, out, command=command, plots=plots, sweep_cmd=sweep_cmd)
    # all or none: a full disk leaves the previous report whole rather than half replaced
    atomic_write_many({**{out / rel: data for rel, data in rep.plots.items()},
                       out / "report.csv": rep.csv.encode(), out / "gains.csv": rep.gains_csv.encode(),
                       out / "report.md": rep.markdown.encode()})
    return out / "report.md"
