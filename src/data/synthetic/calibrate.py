"""Does the synthetic set rank detectors as real Cornell does?
``python -m src.data.synthetic.calibrate (--synthetic DIR | --held-out DIR) --real DIR [--metric M]``.

Give it two folders of finished runs of the same recipes (``detector=...``, with the same budget): one
trained and validated on the synthetic set, one on real Cornell scenes. It pairs the runs by recipe (the
record's ``detector``; runs of one recipe over folds or seeds are averaged), and prints each recipe's
accuracy on both, the gap, both rankings, Spearman's rank correlation, and whether the issue's targets
hold: the same ranking, and every recipe's synthetic accuracy within ``--within`` points of its real one.

``--held-out DIR`` scores the synthetic side on a held-out set instead of the runs' own 89 validation
images (where one image is 1.1 points and the sequential split's few objects set the difficulty): DIR
holds ``python -m src.evaluate`` outputs of the synthetic runs' last checkpoints, all on one set, e.g.
``python -m src.evaluate ckpt=<run>/checkpoints/last.ckpt data=synthetic data.source_options.seed=1
split=all out=DIR/<recipe>``. Each evaluation's recipe is its checkpoint's run's; the real side is then
read by ``--metric`` (default ``val/acc``, the last epoch's, what a last checkpoint scores).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from ...errors import ConfigError, run_or_exit
from ...record import RECORD_NAME
from ...report.results import find_jobs, load_job


def _recipe(job) -> str | None:
    recipe = job.settings.get("detector") or job.overrides.get("detector")
    return str(recipe) if recipe else None


def _means(values: dict[str, list[float]]) -> dict[str, tuple[float, int]]:
    return {k: (float(np.mean(v)), len(v)) for k, v in values.items()}


def recipe_accuracies(root: str | Path, metric: str) -> dict[str, tuple[float, int]]:
    """recipe -> (mean of ``metric`` over its completed runs under ``root``, how many runs)."""
    values: dict[str, list[float]] = {}
    for job in find_jobs(Path(root)):
        recipe, v = _recipe(job), job.value(metric)
        if recipe and v is not None:
            values.setdefault(recipe, []).append(v)
    return _means(values)


def held_out_accuracies(root: str | Path) -> tuple[dict[str, tuple[float, int]], str]:
    """recipe -> (mean accuracy of the ``src.evaluate`` outputs under ``root``, how many), and the set they
    were all scored on, in words. Each output's recipe is read from its checkpoint's run folder; outputs of
    different sets (source, split, image count) are refused, since their accuracies do not compare."""
    values: dict[str, list[float]] = {}
    sets: dict[tuple, list[Path]] = {}
    for path in (job.path / RECORD_NAME for job in find_jobs(Path(root))):   # links followed, as for runs
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if not isinstance(record, dict) or "checkpoint" not in record or "accuracy" not in record:
            continue                                   # not an evaluation (a run's own record, say)
        run = Path(record["checkpoint"]).parent.parent
        job = load_job(run) if run.is_dir() else None
        recipe = _recipe(job) if job is not None else None
        if recipe is None:
            raise ConfigError(f"{path}: the run of its checkpoint {record['checkpoint']} is gone or names no "
                              f"detector, and the recipe is read from it; keep the run folder with its "
                              f".hydra/, or remove this evaluation from {root}")
        data = record.get("data") or {}
        sets.setdefault((data.get("source"), data.get("split"), record.get("split"), record.get("n_images")),
                        []).append(path)
        values.setdefault(recipe, []).append(float(record["accuracy"]))
    if len(sets) > 1:
        raise ConfigError(f"the evaluations under {root} score different sets, which do not compare: "
                          + "; ".join(f"{src} {split}/{part}, {n} images: {', '.join(map(str, paths))}"
                                      for (src, split, part, n), paths in sets.items())
                          + ". Evaluate every checkpoint on the same set (data=..., split=...)")
    if not sets:
        return {}, "no evaluation"
    (_, _, part, n), = sets
    return _means(values), f"held-out accuracy ({n} images, split={part})"


def ranks(values: Sequence[float]) -> np.ndarray:
    """1 for the highest value; ties share their mean rank."""
    v = np.asarray(values, dtype=float)
    order = (-v).argsort(kind="stable")
    r = np.empty(len(v))
    r[order] = np.arange(1, len(v) + 1)
    for x in np.unique(v):
        r[v == x] = r[v == x].mean()
    return r


def spearman(a: Sequence[float], b: Sequence[float]) -> float:
    """Spearman's rank correlation (Pearson's on the ranks); NaN below three pairs."""
    if len(a) < 3:
        return math.nan
    ra, rb = ranks(a), ranks(b)
    ra, rb = ra - ra.mean(), rb - rb.mean()
    den = math.sqrt(float((ra ** 2).sum() * (rb ** 2).sum()))
    return float((ra * rb).sum() / den) if den else math.nan


def calibrate(synthetic: str | Path | None, real: str | Path, metric: str | None = None, within: float = 10.0,
              held_out: str | Path | None = None) -> dict:
    """The table's numbers; ``held_out``: a folder of evaluations that replaces the synthetic runs' own
    ``metric`` (``metric`` then defaults to the real runs' last-epoch ``val/acc``)."""
    metric = metric or ("val/acc" if held_out is not None else "val/acc_last5")
    if held_out is not None:
        syn, syn_metric = held_out_accuracies(held_out)
        where = f"evaluations {held_out}"
    else:
        syn, syn_metric, where = recipe_accuracies(synthetic, metric), metric, f"synthetic {synthetic}"
    rea = recipe_accuracies(real, metric)
    common = sorted(set(syn) & set(rea), key=lambda k: -rea[k][0])
    if len(common) < 2:
        raise ConfigError(f"calibration needs at least two recipes with completed runs ({metric}) in both folders; "
                          f"{where}: {', '.join(sorted(syn)) or 'none'}; real {real}: "
                          f"{', '.join(sorted(rea)) or 'none'}")
    s, r = [syn[k][0] for k in common], [rea[k][0] for k in common]
    rows = [{"recipe": k, "synthetic": syn[k][0], "synthetic_runs": syn[k][1], "real": rea[k][0],
             "real_runs": rea[k][1], "gap_points": 100 * (syn[k][0] - rea[k][0]),
             "rank_synthetic": float(a), "rank_real": float(b)}
            for k, a, b in zip(common, ranks(s), ranks(r))]
    return {"metric": metric, "synthetic_metric": syn_metric, "rows": rows, "spearman": spearman(s, r),
            "same_ranking": bool((ranks(s) == ranks(r)).all()),
            "within": within, "all_within": all(abs(x["gap_points"]) <= within for x in rows),
            "only_synthetic": sorted(set(syn) - set(rea)), "only_real": sorted(set(rea) - set(syn))}


def render(result: dict) -> str:
    lines = [f"| recipe | synthetic {result['synthetic_metric']} | real {result['metric']} | gap, points | rank synthetic "
             f"| rank real |",
             "|---|---|---|---|---|---|"]
    for x in result["rows"]:
        lines.append(f"| {x['recipe']} | {x['synthetic']:.3f} ({x['synthetic_runs']} runs) | {x['real']:.3f} "
                     f"({x['real_runs']} runs) | {x['gap_points']:+.1f} | {x['rank_synthetic']:g} | {x['rank_real']:g} |")
    lines.append("")
    lines.append(f"Spearman's rank correlation: {result['spearman']:.3f}; same ranking: "
                 f"{'yes' if result['same_ranking'] else 'no'}; every recipe within {result['within']:g} points: "
                 f"{'yes' if result['all_within'] else 'no'}")
    for key, where in (("only_synthetic", "only on the synthetic side"), ("only_real", "only on the real side")):
        if result[key]:
            lines.append(f"Not paired ({where}): {', '.join(result[key])}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m src.data.synthetic.calibrate", description=__doc__.splitlines()[0])
    p.add_argument("--synthetic", metavar="DIR", help="runs trained on the synthetic set")
    p.add_argument("--real", required=True, metavar="DIR", help="the same recipes' runs on real Cornell scenes")
    p.add_argument("--metric", default=None, help="the accuracy to compare (default val/acc_last5; with "
                   "--held-out, the real runs' val/acc)")
    p.add_argument("--within", type=float, default=10.0, help="the largest gap, in points (default 10)")
    p.add_argument("--held-out", default=None, metavar="DIR", help="src.evaluate outputs of the synthetic runs' "
                   "checkpoints on one held-out set: the synthetic side's accuracy (--synthetic is then not read)")
    a = p.parse_args(argv)
    if (a.synthetic is None) == (a.held_out is None):
        p.error("give one of --synthetic DIR (the synthetic runs, scored by their own validation) and --held-out "
                "DIR (evaluations of their checkpoints on a held-out set)")
    print(render(run_or_exit(calibrate, a.synthetic, a.real, a.metric, a.within, a.held_out)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
