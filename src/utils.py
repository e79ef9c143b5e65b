"""Small helpers shared across the package: atomic file writes, locks, PNG encoding, provenance, resolvers."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from hydra.errors import InstantiationException
from hydra.utils import instantiate as hydra_instantiate
from omegaconf import OmegaConf
from tqdm import tqdm

from . import paper
from .errors import OutputError, output_error


def atomic_write_many(files) -> None:
    """Write each ``{path: bytes}`` of ``files`` through a temporary file beside it, then rename them all
    into place: a reader never sees half a file, and a write that fails (a read-only folder, a path that is
    a file or a folder, a full disk, ``ulimit -f``) replaces none of them and leaves no temporary file.
    An OS error becomes one :class:`~src.errors.OutputError` naming the path."""
    staged: list[tuple[str, Path]] = []
    umask = os.umask(0)
    os.umask(umask)
    path = None
    try:
        for path, data in files.items():
            path = Path(path)
            if path.is_dir():
                raise IsADirectoryError(21, "Is a directory", str(path))
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
            staged.append((tmp, path))
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(tmp, 0o666 & ~umask)       # mkstemp makes the file private (0600): the usual permissions
        for tmp, path in staged:
            os.replace(tmp, path)
    except BaseException as exc:
        for tmp, _ in staged:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        if isinstance(exc, OSError):
            raise output_error(path, exc) from None
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename
    (:func:`atomic_write_many`): either the old content or the new one, never half a file."""
    atomic_write_many({path: data})


def writable_folder(folder: str | os.PathLike, key: str) -> Path:
    """``folder`` after a probe write: an output folder that cannot take files is a setting to fix before
    any work (an :class:`~src.errors.OutputError` naming ``key``), not a failure of every input later.
    The probe leaves nothing: folders it had to create are removed again."""
    folder = Path(folder)
    created = [p for p in (folder, *folder.parents) if not p.exists()]
    try:
        atomic_write_many({folder / ".rectgrasp-write-probe": b""})
        os.unlink(folder / ".rectgrasp-write-probe")
    except OutputError as exc:
        raise OutputError(f"{key}={folder}: {exc}") from None
    finally:
        for p in created:                   # deepest first
            try:
                p.rmdir()
            except OSError:
                break
    return folder


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def json_bytes(obj) -> bytes:
    """``obj`` as the project's JSON files hold it: indented, keys in order, a final newline."""
    return (json.dumps(obj, indent=2, sort_keys=False, default=str) + "\n").encode()


def atomic_write_json(path: str | os.PathLike, obj) -> None:
    atomic_write_bytes(path, json_bytes(obj))


def shorten(text: str, limit: int = 120) -> str:
    """``text`` itself, or its head plus a hash when longer than ``limit`` (folder names)."""
    text = str(text)
    if len(text) <= limit:
        return text
    return text[: limit - 9] + "~" + hashlib.sha1(text.encode()).hexdigest()[:8]


def register_resolvers() -> None:
    """OmegaConf resolvers the configs use: ``${short:...}``, and ``${paper:KEY}`` (the paper's
    training protocol, :data:`src.paper.PROTOCOL`, so ``conf/experiment/paper.yaml`` restates no figure)."""
    if not OmegaConf.has_resolver("short"):
        OmegaConf.register_new_resolver("short", shorten)
    if not OmegaConf.has_resolver("paper"):
        OmegaConf.register_new_resolver("paper", paper.protocol)


REPO = Path(__file__).resolve().parents[1]


def git_commit(cwd: str | os.PathLike = REPO) -> str | None:
    """The commit of the code that runs (``<sha>``, or ``<sha> with uncommitted changes``);
    None outside a git checkout or without git."""
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10, cwd=cwd)
        if sha.returncode != 0 or not sha.stdout.strip():
            return None
        dirty = subprocess.run(["git", "--no-optional-locks", "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, cwd=cwd)
    except (OSError, subprocess.SubprocessError):
        return None
    suffix = " with uncommitted changes" if dirty.returncode == 0 and dirty.stdout.strip() else ""
    return sha.stdout.strip() + suffix


@contextlib.contextmanager
def file_lock(path: str | os.PathLike):
    """An exclusive advisory lock (``flock``) on ``path``, held for the ``with`` block.

    The lock file also records the holder's process id, for a person
    looking at a stuck build (:func:`process_alive` tells whether it still
    runs; the cache's ``.building`` folders keep their own owner file for
    the stale-build cleanup). The kernel releases the lock when the holder
    dies, even by ``kill -9``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as fh:
        try:
            import fcntl
        except ImportError:         # no advisory locks on this platform: run unlocked
            fcntl = None
        if fcntl is not None:
            fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            fh.seek(0)
            fh.truncate()
            fh.write(f"{os.getpid()}\n")
            fh.flush()
            yield
        finally:
            if fcntl is not None:
                fcntl.flock(fh, fcntl.LOCK_UN)


def process_alive(pid: int) -> bool:
    """Whether a process with id ``pid`` exists on this machine."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:         # exists, owned by someone else
        return True
    return True


def encode_png(rgb) -> bytes:
    """An ``H x W x 3`` uint8 RGB (or ``H x W x 4`` RGBA) array as PNG bytes; the one PNG encoder."""
    arr = np.ascontiguousarray(rgb)
    if arr.ndim == 3 and arr.shape[2] == 4:
        bgr = cv2.cvtColor(arr, cv2.COLOR_RGBA2BGRA)
    elif arr.ndim == 3:
        bgr = cv2.cvtColor(arr, cv2.COLOR_RGB2BGR)
    else:
        bgr = arr
    ok, buf = cv2.imencode(".png", bgr)
    if not ok:
        raise OSError("could not encode PNG")
    return buf.tobytes()


def instantiate(node, **kwargs):
    """``hydra.utils.instantiate`` that lets a constructor's own error through.

    Hydra wraps whatever a ``_target_`` raises in an ``InstantiationException``;
    a user error (an unknown backbone, a bad setting) then reads as a Hydra
    failure. The original exception is re-raised instead, so its one-line
    message reaches the user.
    """
    try:
        return hydra_instantiate(node, **kwargs)
    except InstantiationException as exc:
        cause = exc.__cause__
        if isinstance(cause, Exception):
            raise cause from None
        raise


def stderr_is_terminal() -> bool:
    """Whether progress goes to a terminal (a live bar) or to a file (nohup, SLURM, CI: one line per step
    of work); the one test the trainer's ``enable_progress_bar=auto`` and :class:`LiveBar` share."""
    return bool(getattr(sys.stderr, "isatty", lambda: False)())


class LiveBar:
    """The one progress bar of the long loops that run outside a Trainer (generating the synthetic set, building
    the feature cache, preparing a Cornell folder): tqdm's live bar when stderr is a terminal; in a file
    (nohup, SLURM, CI) no carriage-return frames, only one line on stderr when the loop ends (``<desc>: <n>
    <unit> in <t> s``, or ``stopped after <n>/<total>``). ``enabled=False``: nothing at all. A context
    manager; ``update`` and ``set_postfix`` as tqdm's."""

    def __init__(self, total: int, desc: str, unit: str, enabled: bool = True, **tqdm_kwargs):
        self.enabled, self.live = bool(enabled), bool(enabled) and stderr_is_terminal()
        self.desc, self.unit, self.total, self.n = desc, unit, int(total), 0
        self._t0, self._closed = time.perf_counter(), False
        self._bar = tqdm(total=total, desc=desc, unit=unit, disable=not self.live,
                         **{"dynamic_ncols": True, **tqdm_kwargs})

    def update(self, n: int = 1) -> None:
        self.n += n
        self._bar.update(n)

    def set_postfix(self, *args, **kwargs) -> None:
        self._bar.set_postfix(*args, **kwargs)

    def close(self, stopped: bool = False) -> None:
        if self._closed:
            return
        self._closed = True
        self._bar.close()
        if self.enabled and not self.live:
            took = f"in {time.perf_counter() - self._t0:.1f} s"
            line = (f"{self.desc}: stopped after {self.n}/{self.total} {self.unit} {took}" if stopped else
                    f"{self.desc}: {self.n} {self.unit} {took}")
            print(line, file=sys.stderr, flush=True)

    def __enter__(self) -> "LiveBar":
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self.close(stopped=exc_type is not None)


class Registry(dict):
    """Named things (backbones, dense networks, model families, data sources) by name.

    :meth:`register` is a decorator that refuses a name registered twice for another object;
    :meth:`get_or_raise` names the registered ones on a miss (torchvision's ``register_model`` /
    ``get_model`` pattern).
    """

    def __init__(self, kind: str, plural: str | None = None):
        super().__init__()
        self.kind, self.plural = kind, plural or kind + "s"

    def register(self, name: str):
        def deco(obj):
            if name in self and self[name] is not obj:
                raise ValueError(f"{self.kind} {name!r} is registered twice")
            self[name] = obj
            return obj
        return deco

    def names(self) -> list[str]:
        return sorted(self)

    def get_or_raise(self, name: str, error: type[Exception], hint: str = ""):
        if name not in self:
            raise error(f"unknown {self.kind} {name!r}; registered {self.plural}: {', '.join(self.names())}{hint}")
        return self[name]
