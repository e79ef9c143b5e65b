"""One owner per run folder.

Two trainings into one folder would interleave ``train.log``, mix TensorBoard event files and leave
``metrics.json`` and the checkpoints to whichever wrote last, each exiting 0. So a run takes an exclusive,
non-blocking ``flock`` on ``<folder>/.rectgrasp.lock`` and writes its owner there (pid, host, start time,
command); a second run into the folder is refused with a :class:`~src.errors.ConfigError` naming the
first. The kernel releases the lock when its holder dies, even by ``kill -9``: the file then stays, naming
an owner that no longer holds it, and the next run takes it over with a warning. A clean end removes it.

Hydra writes ``.hydra/`` and opens ``train.log`` before the task function runs, so :class:`RunFolderLock`
(a Hydra callback, ``conf/hydra/default.yaml``) takes the lock first: on the run folder for a single run, on
the sweep folder for a multirun. :func:`src.train.train` takes it again on the job's folder (a no-op where
this process holds it already), which covers jobs that a launcher runs elsewhere and calls without Hydra.
Only a DDP run's rank 0 takes it: the other ranks share its folder.
"""

from __future__ import annotations

import atexit
import contextlib
import json
import logging
import os
import socket
import sys
import time
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import OmegaConf

from .errors import ConfigError

log = logging.getLogger(__name__)

LOCK_NAME = ".rectgrasp.lock"

#: where a DDP launcher (Lightning's, torchrun, Slurm) tells a process its rank, before any Trainer exists
RANK_VARIABLES = ("RANK", "LOCAL_RANK", "NODE_RANK", "SLURM_PROCID")


def launcher_rank() -> int:
    """0 for the process that owns the run's record; non-zero for the other processes of a DDP run
    (Lightning re-runs the training script in each, with ``LOCAL_RANK`` / ``NODE_RANK`` set)."""
    for name in RANK_VARIABLES:
        value = os.environ.get(name, "0").strip() or "0"
        if value.isdigit() and int(value) != 0:
            return int(value)
    return 0


#: the folders this process holds, by resolved path: [open lock file, depth of nested holds]
_HELD: dict[Path, list] = {}


def _owner_text(owner: dict[str, Any] | None) -> str:
    if not owner:
        return "an unknown process"
    when = owner.get("started")
    when = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(when)) if isinstance(when, (int, float)) else "?"
    text = f"pid {owner.get('pid', '?')} on host {owner.get('host', '?')}, started {when}"
    if owner.get("command"):
        text += f": {owner['command']}"
    return text


def read_owner(folder: str | os.PathLike) -> dict[str, Any] | None:
    """The owner recorded in ``folder``'s lock file, or None (no file, or not one this module wrote)."""
    try:
        owner = json.loads((Path(folder) / LOCK_NAME).read_text())
    except (OSError, ValueError):
        return None
    return owner if isinstance(owner, dict) else None


def acquire(folder: str | os.PathLike) -> bool:
    """Take ``folder``'s lock for this process (created with the folder if need be).

    Returns False when this process already holds it (a nested hold, counted), True when newly taken.
    Raises :class:`ConfigError` when another live process holds it.
    """
    folder = Path(folder)
    key = folder.resolve()
    if key in _HELD:
        _HELD[key][1] += 1
        return False
    try:
        import fcntl
    except ImportError:             # no advisory locks on this platform: run unlocked
        fcntl = None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fh = open(folder / LOCK_NAME, "a+")
    except OSError as exc:
        raise ConfigError(f"run folder {folder}: cannot create its lock file ({exc.strerror or exc}); "
                          "choose a folder you can write (hydra.run.dir=...)") from None
    while fcntl is not None:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise ConfigError(
                f"run folder {folder} is in use by another run ({_owner_text(read_owner(folder))}); two runs "
                "in one folder would mix their logs, TensorBoard events, checkpoints and metrics.json. Wait "
                "for it to end, or give this run a folder of its own (hydra.run.dir=... or hydra.sweep.dir=...)"
            ) from None
        try:
            same = os.path.samestat(os.fstat(fh.fileno()), os.stat(folder / LOCK_NAME))
        except OSError:
            same = False
        if same:
            break
        fh.close()                  # its owner removed the file as we locked it: lock the new one
        fh = open(folder / LOCK_NAME, "a+")
    previous = read_owner(folder)
    if previous and not (previous.get("pid") == os.getpid() and previous.get("host") == socket.gethostname()):
        log.warning("run folder %s: taking over the lock of a run that ended without releasing it (%s)",
                    folder, _owner_text(previous))
    owner = {"pid": os.getpid(), "host": socket.gethostname(), "started": round(time.time(), 3),
             "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]) if sys.argv and sys.argv[0] else ""}
    fh.seek(0)
    fh.truncate()
    fh.write(json.dumps(owner) + "\n")
    fh.flush()
    _HELD[key] = [fh, 1]
    return True


def release(folder: str | os.PathLike) -> None:
    """Let go of one hold on ``folder``; the last removes the lock file and unlocks it."""
    key = Path(folder).resolve()
    held = _HELD.get(key)
    if held is None:
        return
    held[1] -= 1
    if held[1] > 0:
        return
    fh = _HELD.pop(key)[0]
    try:
        os.unlink(Path(folder) / LOCK_NAME)     # while still locked: nobody takes a file that is going away
    except OSError:
        pass
    fh.close()                                  # closing the file releases the flock


@atexit.register
def _release_all() -> None:
    """At exit (an error's ``SystemExit`` included, which skips Hydra's end-of-run hooks): let go of every
    folder still held, so that no lock file is left behind to read as a stale run."""
    for key in list(_HELD):
        _HELD[key][1] = 1
        release(key)


@contextlib.contextmanager
def hold(folder: str | os.PathLike):
    """``acquire`` ``folder`` for the ``with`` block (rank 0 only; other DDP ranks share the folder)."""
    if launcher_rank() != 0:
        yield
        return
    acquire(folder)
    try:
        yield
    finally:
        release(folder)


class RunFolderLock(Callback):
    """Hydra callback: the run (or sweep) folder's lock, taken before Hydra writes into the folder's
    ``.hydra/`` and released when the run or sweep ends. A refusal is one ``error:`` line, exit status 2."""

    def _take(self, config, key: str) -> None:
        if launcher_rank() != 0:
            return
        try:
            folder = OmegaConf.select(config, key)
        except Exception:           # noqa: BLE001 - a folder only Hydra's job runtime can resolve: train() locks it
            return
        if not folder:
            return
        try:
            acquire(str(folder))
        except ConfigError as exc:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            raise SystemExit(2) from None
        self._folder = str(folder)

    def _drop(self) -> None:
        folder = getattr(self, "_folder", None)
        if folder is not None:
            release(folder)
            self._folder = None

    def on_run_start(self, config, **kwargs: Any) -> None:
        self._take(config, "hydra.run.dir")

    def on_run_end(self, config, **kwargs: Any) -> None:
        self._drop()

    def on_multirun_start(self, config, **kwargs: Any) -> None:
        self._take(config, "hydra.sweep.dir")

    def on_multirun_end(self, config, **kwargs: Any) -> None:
        self._drop()
