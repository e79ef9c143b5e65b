"""Hydra's end-of-sweep hook: ``on_multirun_end`` writes the report into the sweep folder
(registered in ``conf/hydra/default.yaml`` as ``src.report.ReportCallback``)."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import OmegaConf

from .render import write_report
from .results import sweep_command

log = logging.getLogger(__name__)


class ReportCallback(Callback):
    """Writes the report into the sweep folder when a multirun ends; logs and never raises, so a report
    problem cannot fail a sweep."""

    def __init__(self, enabled: bool = True, out: str | None = None, plots: bool = True):
        self.enabled, self.out, self.plots = bool(enabled), out, bool(plots)

    def on_multirun_end(self, config, **kwargs: Any) -> None:
        if not self.enabled:
            return
        try:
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
