"""Hydra's end-of-sweep hook: ``on_multirun_end`` writes the report into the sweep folder and sets the
sweep's exit status (registered in ``conf/hydra/default.yaml`` as ``src.report.ReportCallback``)."""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import OmegaConf

from .render import write_report
from .results import find_jobs, planned_jobs, sweep_command

log = logging.getLogger(__name__)


class ReportCallback(Callback):
    """Writes the report into the sweep folder when a multirun ends; a report problem is logged and never
    fails the sweep. Then, with ``exit_nonzero`` (the default), a sweep in which any job did not complete
    exits with status 1, its last line saying how many failed and where: a failing job only records its
    failure (``src.train.main`` returns NaN so that the other jobs run), so without this a sweep would exit
    0 whatever happened. ``exit_nonzero=false`` keeps exit status 0.

    Both happen in this one callback because Hydra calls the ``on_multirun_end`` hooks in reverse order
    and a ``SystemExit`` skips those after it: the exit must come after the report.
    """

    def __init__(self, enabled: bool = True, out: str | None = None, plots: bool = True, exit_nonzero: bool = True):
        self.enabled, self.out, self.plots, self.exit_nonzero = bool(enabled), out, bool(plots), bool(exit_nonzero)

    def on_multirun_end(self, config, **kwargs: Any) -> None:
        sweep_dir = Path(str(OmegaConf.select(config, "hydra.sweep.dir")))
        report = self._write_report(config, sweep_dir) if self.enabled else None
        if self.exit_nonzero:
            exit_if_jobs_failed(sweep_dir, report)

    def _write_report(self, config, sweep_dir: Path) -> Path | None:
        try:
            ov = OmegaConf.select(config, "hydra.overrides")
            ov = OmegaConf.to_container(ov, resolve=False) if ov is not None else {}
            cmd = sweep_command(ov.get("hydra") or [], ov.get("task") or []) if ov else None
            if not sweep_dir.is_dir():
                log.warning("no report: the sweep folder %s does not exist", sweep_dir)
                return None
            path = write_report(sweep_dir, self.out, command="src.report.ReportCallback at the end of the sweep",
                                plots=self.plots, sweep_cmd=cmd)
            log.info("sweep report: %s", path)
            return path
        except Exception as exc:  # noqa: BLE001 - a report must never fail the sweep
            log.error("the sweep report could not be written: %s: %s", type(exc).__name__, exc, exc_info=True)
            return None


def exit_if_jobs_failed(sweep_dir: Path, report: Path | None = None) -> None:
    """``SystemExit(1)`` when a job of the sweep in ``sweep_dir`` did not complete (failed, interrupted, or
    left no record), after logging each and, last, ``k of n jobs failed`` with the sweep folder."""
    try:
        jobs = find_jobs(sweep_dir) if sweep_dir.is_dir() else []
    except Exception as exc:  # noqa: BLE001 - unreadable folder: say so, and keep the old exit status
        log.error("could not count the sweep's failed jobs in %s: %s: %s", sweep_dir, type(exc).__name__, exc)
        return
    failed = [j for j in jobs if not j.ok]
    planned = planned_jobs(sweep_dir)
    never = max(0, planned - len(jobs)) if planned is not None else 0     # killed before they started
    if not failed and not never:
        return
    for j in failed:
        log.error("job %s %s: %s", j.path.name, j.status, j.error)
    total = max(planned or 0, len(jobs))
    line = (f"{len(failed) + never} of {total} jobs failed" + (f" ({never} never started)" if never else "")
            + f"; sweep folder: {sweep_dir}" + (f" (report: {report})" if report is not None else ""))
    log.error("%s", line)
    print(line, file=sys.stderr, flush=True)
    raise SystemExit(1)
