"""Sweep reports: ``python -m src.report SWEEP_DIR [--out DIR] [--no-plots]``.

Reads every job of a sweep (a folder under ``SWEEP_DIR`` holding a
``metrics.json`` or a ``.hydra/overrides.yaml``) and writes, into ``--out``
(default: ``SWEEP_DIR``):

* ``report.md``: one table per experiment (jobs grouped by their
  ``experiment_name``), one row per configuration (the swept axes, pooled over
  seeds and cross-validation folds), with the final validation accuracy's
  mean, std, min and max, the best epoch's accuracy, wall time and status,
  and, where the records carry them, top-k accuracy, the fixed-grasp floor,
  the label-free re-evaluation, parameter counts and batch-1 latency;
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

The modules, each importing only those above it:

* :mod:`.results`: the jobs of a sweep folder, grouped into rows and groups;
* :mod:`.gains`: gains between rows, and which rows are the paper's pipeline
  (its figures: :mod:`src.paper`);
* :mod:`.text`: how numbers, tables and jobs are written;
* :mod:`.columns`: the optional columns, shown where the records have them;
* :mod:`.plots`: the PNG plots (matplotlib, imported only to draw);
* :mod:`.render`: ``report.md``, ``report.csv``, ``gains.csv``; writing them;
* :mod:`.callback`: :class:`ReportCallback`, Hydra's ``on_multirun_end`` hook,
  which logs and never raises, so a report problem cannot fail a sweep, and
  then makes a sweep with a failed job exit with status 1 (``exit_nonzero``);
* ``__main__``: the command line.

Importing this package is cheap, because Hydra instantiates the callback for
every run.
"""

from .callback import ReportCallback
from .gains import GainSpec, compute_gains, gain_between
from .render import build_report, write_report
from .results import Group, Job, Row, build_groups, find_jobs, parse_overrides
from .text import CROP_LABELS

__all__ = ["CROP_LABELS", "GainSpec", "Group", "Job", "ReportCallback", "Row", "build_groups", "build_report",
           "compute_gains", "find_jobs", "gain_between", "parse_overrides", "write_report"]
