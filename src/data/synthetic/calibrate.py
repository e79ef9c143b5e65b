"""Does the synthetic set rank detectors as real Cornell does?
``python -m src.data.synthetic.calibrate --synthetic DIR --real DIR [--metric val/acc_last5]``.

Give it two folders of finished runs of the same recipes (``detector=...``, with the same budget): one
trained and validated on the synthetic set, one on real Cornell scenes. It pairs the runs by recipe (the
record's ``detector``; runs of one recipe over folds or seeds are averaged), and prints each recipe's
accuracy on both, the gap, both rankings, Spearman's rank correlation, and whether the issue's targets
hold: the same ranking, and every recipe's synthetic accuracy within ``--within`` points of its real one.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from ...errors import ConfigError, run_or_exit
from ...report.results import find_jobs


def recipe_accuracies(root: str | Path, metric: str) -> dict[str, tuple[float, int]]:
    """recipe -> (mean of ``metric`` over its completed runs under ``root``, how many runs)."""
    values: dict[str, list[float]] = {}
    for job in find_jobs(Path(root)):
        recipe = job.settings.get("detector") or job.overrides.get("detector")
        v = job.value(metric)
        if recipe and v is not None:
            values.setdefault(str(recipe), []).append(v)
    return {k: (float(np.mean(v)), len(v)) for k, v in values.items()}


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


def calibrate(synthetic: str | Path, real: str | Path, metric: str = "val/acc_last5", within: float = 10.0) -> dict:
    syn, rea = recipe_accuracies(synthetic, metric), recipe_accuracies(real, metric)
    common = sorted(set(syn) & set(rea), key=lambda k: -rea[k][0])
    if len(common) < 2:
        raise ConfigError(f"calibration needs at least two recipes with completed runs ({metric}) in both folders; "
                          f"synthetic {synthetic}: {', '.join(sorted(syn)) or 'none'}; real {real}: "
                          f"{', '.join(sorted(rea)) or 'none'}")
    s, r = [syn[k][0] for k in common], [rea[k][0] for k in common]
    rows = [{"recipe": k, "synthetic": syn[k][0], "synthetic_runs": syn[k][1], "real": rea[k][0],
             "real_runs": rea[k][1], "gap_points": 100 * (syn[k][0] - rea[k][0]),
             "rank_synthetic": float(a), "rank_real": float(b)}
            for k, a, b in zip(common, ranks(s), ranks(r))]
    return {"metric": metric, "rows": rows, "spearman": spearman(s, r),
            "same_ranking": bool((ranks(s) == ranks(r)).all()),
            "within": within, "all_within": all(abs(x["gap_points"]) <= within for x in rows),
            "only_synthetic": sorted(set(syn) - set(rea)), "only_real": sorted(set(rea) - set(syn))}


def render(result: dict) -> str:
    lines = [f"| recipe | synthetic {result['metric']} | real {result['metric']} | gap, points | rank synthetic | rank real |",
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
    p.add_argument("--synthetic", required=True, metavar="DIR", help="runs trained on the synthetic set")
    p.add_argument("--real", required=True, metavar="DIR", help="the same recipes' runs on real Cornell scenes")
    p.add_argument("--metric", default="val/acc_last5", help="the accuracy to compare (default val/acc_last5)")
    p.add_argument("--within", type=float, default=10.0, help="the largest gap, in points (default 10)")
    a = p.parse_args(argv)
    print(render(run_or_exit(calibrate, a.synthetic, a.real, a.metric, a.within)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
