"""A sweep's results: its jobs (one folder each), read into :class:`Job`, grouped into :class:`Row` s
(one configuration, pooled over seeds and folds) and :class:`Group` s (one experiment).

A job is a folder holding a ``metrics.json`` (written by :func:`src.record.write_record`) or a
``.hydra/overrides.yaml``; its settings come from the record's ``config`` block, else from its
``.hydra/config.yaml`` (resolved, so ``${paper:...}`` reads as the number), both named by
:data:`src.record.SETTINGS`.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import shlex
import statistics
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import yaml
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf

from ..record import FORMER_PATHS, RECORD_NAME, SETTING_PATHS, SETTINGS
from ..renamed import current_overrides

log = logging.getLogger(__name__)

#: an override key -> the setting it changes (config groups and their dotted paths)
_AXIS_SETTING = {path: name for name, path in SETTING_PATHS.items()}
_AXIS_SETTING.update({"backbone": "backbone", "depth": "depth", "augmentation": "augmentation",
                      "experiment": "experiment", "model/net": "net",
                      # the keys before the view node and model.angle / model.output_norm (older sweeps)
                      "data.crop_center": "crop_center", "data.crop_size": "crop_size", "data.input_size": "input_size",
                      "angle": "angle", "output_norm": "output_norm"})
#: settings whose values are replicates, pooled within a row
REPLICATE_SETTINGS = ("seed", "fold")


def setting_of(axis: str) -> str:
    return _AXIS_SETTING.get(axis, axis)


def matches(settings: dict, spec: dict) -> bool:
    return all(k in settings and settings[k] == v for k, v in spec.items())


def stats(values: Sequence[float]) -> dict[str, float]:
    """n, mean, sample std (n − 1; nan for one value), min, max; nan everywhere for none."""
    if not (n := len(values)):
        return {"n": 0, "mean": math.nan, "std": math.nan, "min": math.nan, "max": math.nan}
    return {"n": n, "mean": statistics.fmean(values), "std": statistics.stdev(values) if n > 1 else math.nan,
            "min": min(values), "max": max(values)}


def _number(v: Any) -> float | None:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    return float(v) if ok else None


# --------------------------------------------------------------------------- one job

@dataclass
class Job:
    path: Path
    num: int | None
    overrides: dict[str, str]
    settings: dict[str, Any]
    status: str                      # completed | failed | diverged | interrupted | missing
    error: str | None = None
    metrics: dict[str, float] = field(default_factory=dict)
    history: list[dict] = field(default_factory=list)
    wall_time_s: float | None = None
    best_epoch: int | None = None
    data: dict | None = None
    mtime: float | None = None
    model: dict = field(default_factory=dict)        # family, parameters, trainable_parameters
    latency_ms: dict = field(default_factory=dict)   # batch1_forward_median, ...

    @property
    def ok(self) -> bool:
        return self.status == "completed"

    @property
    def experiment(self) -> str | None:
        return self.settings.get("experiment") or self.overrides.get("experiment") or None

    def value(self, metric: str) -> float | None:
        return _number(self.metrics.get(metric)) if self.ok else None

    def field_value(self, dotted: str) -> float | None:
        """A number of the record outside ``metrics`` (``wall_time_s``, ``model.parameters``), or None."""
        head, _, rest = dotted.partition(".")
        v: Any = getattr(self, head, None)
        for part in rest.split(".") if rest else ():
            v = v.get(part) if isinstance(v, dict) else None
        return _number(v)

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


def yaml_load(path: Path) -> Any:
    with open(path, encoding="utf-8") as fh:
        return yaml.safe_load(fh)


def config_settings(cfg_file: Path) -> dict[str, Any]:
    """The :data:`src.record.SETTINGS` of a job's ``.hydra/config.yaml``, interpolations resolved;
    a key that is absent or does not resolve here (``${hydra:...}`` outside Hydra) is left out.
    ``${paper:...}`` resolves: importing :mod:`src` registered the resolvers."""
    cfg = OmegaConf.load(cfg_file)
    out = {}
    for name, (path, cast) in SETTINGS.items():
        v = OmegaConf.select(cfg, path, default=None, throw_on_resolution_failure=False)
        if v is None and name in FORMER_PATHS:
            v = OmegaConf.select(cfg, FORMER_PATHS[name], default=None, throw_on_resolution_failure=False)
        if v is not None:
            out[name] = cast(v)
    return out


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
            overrides = parse_overrides(yaml_load(ov_file) or [])
        except Exception as exc:  # noqa: BLE001 - a broken file is reported, not fatal
            log.warning("cannot read %s: %s", ov_file, exc)
    cfg_file = job_dir / ".hydra" / "config.yaml"
    if cfg_file.is_file():
        try:
            settings = config_settings(cfg_file)
        except Exception as exc:  # noqa: BLE001
            log.warning("cannot read %s: %s", cfg_file, exc)
    job = Job(path=job_dir, num=_job_num(job_dir.name), overrides=overrides, settings=settings,
              status="missing")
    mfile = job_dir / RECORD_NAME
    if not mfile.is_file():
        err = _last_log_error(job_dir)
        job.error = f"no {RECORD_NAME}: the job is still running, was killed, or crashed before training" + (
            f"; last error in its log: {err}" if err else "")
        return job
    try:
        record = json.loads(mfile.read_text())
    except (OSError, ValueError) as exc:
        job.status, job.error = "failed", f"unreadable {RECORD_NAME}: {exc}"
        return job
    job.mtime = mfile.stat().st_mtime
    job.status = str(record.get("status", "failed"))
    job.error = record.get("error")
    if job.status not in ("completed",) and not job.error:
        job.error = f"status {job.status}"
    # the record's settings are already resolved; None: a setting older records did not keep
    job.settings.update({k: v for k, v in (record.get("config") or {}).items() if v is not None})
    job.metrics = {k: v for k, v in (record.get("metrics") or {}).items() if isinstance(v, (int, float))}
    job.history = list(record.get("history") or [])
    job.wall_time_s = record.get("wall_time_s")
    job.best_epoch = record.get("best_epoch")
    job.data = record.get("data")
    job.model = dict(record.get("model") or {})
    job.latency_ms = dict(record.get("latency_ms") or {})
    if record.get("git_commit"):
        job.settings["git_commit"] = record["git_commit"]
    return job


def find_jobs(root: Path) -> list[Job]:
    """Every job folder under ``root`` (``root`` itself when it is one), in sweep order; links to folders are
    followed (runs gathered from several sweeps by links), each real folder once."""
    root = Path(root)
    found: list[Path] = []
    seen: set[str] = set()
    for dirpath, dirnames, filenames in os.walk(root, followlinks=True):
        d, real = Path(dirpath), os.path.realpath(dirpath)
        if real in seen:              # a link loop, or a second link to one folder
            dirnames[:] = []
            continue
        seen.add(real)
        if RECORD_NAME in filenames or (d / ".hydra" / "overrides.yaml").is_file():
            found.append(d)
            dirnames[:] = []          # a job's subfolders (checkpoints, tensorboard) are not jobs
            continue
        dirnames[:] = sorted(x for x in dirnames if x not in ("plots", ".submitit", "__pycache__"))
    jobs = [load_job(d) for d in found]
    jobs.sort(key=lambda j: (str(j.path.parent), j.num if j.num is not None else 1 << 30, j.path.name))
    return jobs


BASIC_SWEEPER = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"


def planned_jobs(sweep_dir: Path) -> int | None:
    """How many jobs the sweep in ``sweep_dir`` planned (its ``multirun.yaml``): for Hydra's basic sweeper, the
    product of the choices of its sweep overrides (``hydra.sweeper.params``, then the command line's, which win
    on the same key). None for another sweeper (Optuna plans as it goes) or without the file."""
    try:
        cfg = yaml_load(Path(sweep_dir) / "multirun.yaml") or {}
        hydra_cfg = cfg.get("hydra", {})
        if (hydra_cfg.get("sweeper") or {}).get("_target_") != BASIC_SWEEPER:
            return None
        by_key = {str(k): f"{k}={v}" for k, v in ((hydra_cfg["sweeper"].get("params")) or {}).items()}
        for o in (hydra_cfg.get("overrides") or {}).get("task") or []:
            by_key[str(o).split("=", 1)[0]] = str(o)
        n = 1
        for override in OverridesParser.create().parse_overrides(list(by_key.values())):
            if override.is_sweep_override():
                n *= len(list(override.sweep_string_iterator()))
        return n
    except Exception:  # noqa: BLE001 - an unreadable plan: the report counts the jobs it finds
        return None


def sweep_command(hydra_overrides: Sequence[str], task_overrides: Sequence[str]) -> str:
    hydra_ov = [o for o in hydra_overrides if not o.startswith("hydra.mode=")]
    return " ".join([SWEEP_PREFIX, *(shlex.quote(str(o)) for o in [*hydra_ov, *task_overrides])])


SWEEP_PREFIX = "python -m src.train -m"


def current_command(cmd: str) -> str | None:
    """A :func:`sweep_command` in today's keys (:func:`src.renamed.current_overrides`), or None when it is."""
    if not cmd.startswith(SWEEP_PREFIX + " "):
        return None
    args = shlex.split(cmd[len(SWEEP_PREFIX):])
    new = current_overrides(args)
    return " ".join([SWEEP_PREFIX, *(shlex.quote(a) for a in new)]) if new != args else None


def sweep_commands(root: Path) -> list[str]:
    """The commands that made the sweeps under ``root``, from their ``multirun.yaml``."""
    out = []
    paths = ([root / "multirun.yaml"] if (root / "multirun.yaml").is_file()
             else sorted(root.glob("*/multirun.yaml")) + sorted(root.glob("*/*/multirun.yaml")))
    for p in paths:
        try:
            ov = (yaml_load(p) or {}).get("hydra", {}).get("overrides", {})
            cmd = sweep_command(ov.get("hydra") or [], ov.get("task") or [])
        except Exception:  # noqa: BLE001
            continue
        if cmd not in out:
            out.append(cmd)
    return out


# --------------------------------------------------------------------------- rows and groups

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
        return stats([v for v in (j.value(metric) for j in self.jobs) if v is not None])

    def label(self, axes: Sequence[str]) -> str:
        return ", ".join(f"{a}={self.key.get(a, '')}" for a in axes) if axes else self.plain_label

    def short_label(self, axes: Sequence[str]) -> str:
        return " / ".join(self.key.get(a, "") or "default" for a in axes) if axes else self.plain_label

    @property
    def plain_label(self) -> str:
        """A row of a group with no axis: the detector recipe its jobs share (``detector=unet`` run under
        ``experiment=cornell_quick`` is a unet row, not a cornell_quick one), else the group's name."""
        return shared_recipe(self.jobs) or self.group

    @property
    def recipe_note(self) -> str | None:
        """:attr:`plain_label` where it says more than the group's name (the recipe), else None."""
        return self.plain_label if self.plain_label != self.group else None

    @property
    def status(self) -> str:
        ok = len(self.ok_jobs)
        failed = sum(j.status in ("failed", "diverged", "interrupted") for j in self.jobs)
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

    def mean_of(self, dotted: str) -> float:
        """The mean over the completed jobs of a record number outside ``metrics`` (:meth:`Job.field_value`)."""
        vals = [v for v in (j.field_value(dotted) for j in self.ok_jobs) if v is not None]
        return statistics.fmean(vals) if vals else math.nan


@dataclass
class Group:
    name: str                      # the experiment, or "sweep"
    jobs: list[Job]
    axes: list[str]
    fixed: dict[str, str]
    rows: list[Row]

    @property
    def title(self) -> str:
        """The group's name, and the recipe its jobs share when it is not the group's own and the rows are
        named by their axes (``experiment=cornell_quick detector=unet data.split=image,object``)."""
        recipe = shared_recipe(self.jobs)
        return f"{self.name}, recipe {recipe}" if self.axes and recipe and recipe != self.name else self.name

    @property
    def slug(self) -> str:
        return re.sub(r"[^A-Za-z0-9_.-]+", "_", self.name).strip("_") or "sweep"


def shared_recipe(jobs: Sequence[Job]) -> str | None:
    """The detector recipe (``detector=``) every job that names one shares, or None (none, or several)."""
    recipes = {str(j.settings["detector"]) for j in jobs if j.settings.get("detector")}
    return next(iter(recipes)) if len(recipes) == 1 else None


def _group_name(job: Job, root: Path | None) -> str:
    if job.experiment:
        return job.experiment
    rel = os.path.relpath(job.path.parent, root) if root is not None else "."
    return "sweep" if rel in (".", "..") or rel.startswith("..") else f"sweep {Path(rel).as_posix()}"


def _axes(jobs: Sequence[Job]) -> tuple[list[str], dict[str, str]]:
    """The overrides that vary across ``jobs`` (the axes, in override order) and those that do not;
    replicates (seed, fold) and the experiment are neither."""
    keys: list[str] = []
    for j in jobs:
        keys += [k for k in j.overrides if k not in keys]
    varying, fixed = [], {}
    for k in keys:
        if setting_of(k) in REPLICATE_SETTINGS or setting_of(k) == "experiment":
            continue
        vals = {j.overrides.get(k, "") for j in jobs}
        if len(vals) > 1:
            varying.append(k)
        else:
            fixed[k] = next(iter(vals))
    return varying, fixed


def _rows(name: str, jobs: Sequence[Job], axes: Sequence[str]) -> list[Row]:
    """One row per configuration (axis values) and crop protocol, jobs in sweep order."""
    rows: dict[tuple, Row] = {}
    unknown = []
    for j in jobs:
        key = {a: j.overrides.get(a, "") for a in axes}
        # (sweeps before the view node swept data.crop_center)
        crop = j.settings.get("crop_center", j.overrides.get("view.crop_center", j.overrides.get("data.crop_center")))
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
    order = {id(j): i for i, j in enumerate(jobs)}
    for r in rows.values():
        r.jobs.sort(key=lambda j: order[id(j)])
    return list(rows.values())


def build_groups(jobs: Sequence[Job], root: Path | None = None) -> list[Group]:
    """One group per experiment; jobs without one form a group per sweep folder."""
    by_name: dict[str, list[Job]] = {}
    for j in jobs:
        by_name.setdefault(_group_name(j, root), []).append(j)
    groups = []
    for name, gjobs in by_name.items():
        varying, fixed = _axes(gjobs)
        groups.append(Group(name=name, jobs=gjobs, axes=varying, fixed=fixed, rows=_rows(name, gjobs, varying)))
    return groups
