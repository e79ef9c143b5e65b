"""The report's optional columns: numbers that only some records carry, shown where a group's jobs
have them and left out where none does (older records, other models).

* ``val/acc_last5``: the mean top-1 of the last five epochs (steadier than the final epoch's);
* ``val/acc_top{k}``: top-k accuracy beside the top-1 ``val/acc``;
* ``val/acc_constant``: the fixed-grasp floor (one grasp for every image) of the same images;
* ``val_labelfree/...``: a GT-centred job's checkpoint evaluated again with the label-free image-centred
  crop (its accuracy, top-k, and the fixed-grasp floor under that protocol);
* ``val_gt/...``: a label-free job's checkpoint evaluated again with the GT-centred crop (likewise);
* ``model.parameters`` / ``model.trainable_parameters`` and ``latency_ms.batch1_forward_median``: the
  cost of a model family, beside the training wall time.

Each column is the mean over a row's completed jobs.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Callable, Sequence

from .results import Job, Row
from .text import count, ms, pct

_TOPK = re.compile(r"^(val|val_labelfree|val_gt)/acc_top(\d+)$")


@dataclass(frozen=True)
class Column:
    header: str                        # in report.md
    csv: str                           # in report.csv
    source: str                        # a metric name, or a record field (``model.parameters``)
    metric: bool                       # from ``metrics`` (accuracies, fractions) or a record field
    show: Callable[[float | None], str]
    slot: str                          # where it stands: accuracy (beside top-1), floor, cost, latency

    def value(self, job: Job) -> float | None:
        return job.value(self.source) if self.metric else job.field_value(self.source)

    def mean(self, row: Row) -> float:
        return row.stats(self.source)["mean"] if self.metric else row.mean_of(self.source)


def _metric(header: str, name: str, slot: str) -> Column:
    return Column(header, name.replace("/", "_") + "_mean", name, True, pct, slot)


def _topk(jobs: Sequence[Job], prefix: str) -> list[int]:
    ks = {int(m.group(2)) for j in jobs for k in j.metrics if (m := _TOPK.match(k)) and m.group(1) == prefix}
    return sorted(ks)


def candidates(jobs: Sequence[Job]) -> list[Column]:
    """Every optional column, in table order (top-k ones for the k the jobs' metrics name)."""
    cols = [_metric("last-5 mean %", "val/acc_last5", "accuracy")]
    cols += [_metric(f"top-{k} %", f"val/acc_top{k}", "accuracy") for k in _topk(jobs, "val")]
    cols += [_metric("fixed-grasp floor %", "val/acc_constant", "floor"),
             _metric("label-free %", "val_labelfree/acc", "floor")]
    cols += [_metric(f"label-free top-{k} %", f"val_labelfree/acc_top{k}", "floor")
             for k in _topk(jobs, "val_labelfree")]
    cols += [_metric("label-free floor %", "val_labelfree/acc_constant", "floor"),
             _metric("GT-centred %", "val_gt/acc", "floor")]
    cols += [_metric(f"GT-centred top-{k} %", f"val_gt/acc_top{k}", "floor") for k in _topk(jobs, "val_gt")]
    cols += [_metric("GT-centred floor %", "val_gt/acc_constant", "floor"),
             Column("parameters", "parameters", "model.parameters", False, count, "cost"),
             Column("trainable parameters", "trainable_parameters", "model.trainable_parameters", False, count,
                    "cost"),
             Column("latency ms (batch 1)", "latency_batch1_forward_median_ms", "latency_ms.batch1_forward_median",
                    False, ms, "latency")]
    return cols


def present(jobs: Sequence[Job]) -> list[Column]:
    """The optional columns that at least one of ``jobs`` has a value for."""
    return [c for c in candidates(jobs) if any(c.value(j) is not None for j in jobs)]


def in_slot(columns: Sequence[Column], slot: str) -> list[Column]:
    return [c for c in columns if c.slot == slot]
