"""The errors a user can cause and fix.

Every one derives from :class:`RectgraspError`; the command-line tools catch
that one base and print its message as a single ``error:`` line (exit status
2), without a traceback. A message says what is wrong, where (the file or the
config key) and what to do. The subclasses only group the messages by where
they come from; code that needs to tell them apart catches the subclass.

Anything else that escapes is a bug and keeps its traceback.
"""

from __future__ import annotations

import errno
import sys
import traceback


class RectgraspError(Exception):
    """A mistake the user can fix; the message says what, where and how."""


class ConfigError(RectgraspError, ValueError):
    """A configuration value that cannot work; the message names the key."""


class DataError(RectgraspError, ValueError):
    """A data file or data set that cannot be read as asked; the message names the file."""


class CheckpointError(RectgraspError, ValueError):
    """A checkpoint that is missing, unreadable or not a rectgrasp one; the message names the file."""


class TrainingDiverged(RectgraspError):
    """The training loss went non-finite; the message names the batch's samples. The run records
    ``status: diverged`` (never ``completed``)."""


class OutputError(RectgraspError, OSError):
    """An output that cannot be written (read-only folder, a path that is a file or a folder, a full disk);
    the message names the path. Nothing half-written is left (:func:`src.utils.atomic_write_many`)."""


#: what an OS error number means for a write, and what to do about it
_WRITE_REASONS = {
    "EACCES": "permission denied", "EPERM": "permission denied", "EROFS": "the file system is read-only",
    "ENOSPC": "the disk is full", "EDQUOT": "the disk quota is exhausted",
    "EFBIG": "the file is larger than this process may write (ulimit -f) or the file system holds",
    "EISDIR": "it is a folder; name a file", "ENOTDIR": "a part of the path is a file, not a folder",
    "EEXIST": "a part of the path is a file, not a folder", "ENAMETOOLONG": "the name is too long",
}


def output_error(path, exc: OSError) -> OutputError:
    """``exc`` (raised writing ``path``) as one line naming the path, the reason and what to do."""
    reason = _WRITE_REASONS.get(errno.errorcode.get(exc.errno or 0, ""), exc.strerror or str(exc))
    return OutputError(f"cannot write {path}: {reason}; free space or choose another output path "
                       "(nothing was half-written)")


def positive_int(value, key: str) -> int:
    """``value`` as a whole number >= 1; else a :class:`ConfigError` naming ``key`` (e.g. ``threads``)."""
    try:
        n = int(value)
        ok = not isinstance(value, bool) and n == float(value) and n >= 1
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ConfigError(f"{key}={value!r}: must be a whole number, at least 1")
    return n


#: what the command-line tools report as one line: ours, and a missing file named by the OS
USER_ERRORS: tuple[type[BaseException], ...] = (RectgraspError, FileNotFoundError)


#: a command's exit status when it could not do its work: a bad setting, an unwritable output, or a crash
#: (1 is kept for "ran, but some inputs failed": predict's images, a sweep's jobs)
EXIT_SETUP = 2


def run_or_exit(fn, *args, **kwargs):
    """``fn(*args, **kwargs)``; a user error becomes one ``error:`` line on stderr and exit status 2, and
    so does a crash (after its traceback), so that exit status 1 keeps one meaning: some inputs failed."""
    try:
        return fn(*args, **kwargs)
    except USER_ERRORS as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        raise SystemExit(EXIT_SETUP) from None
    except Exception as exc:  # noqa: BLE001 - a bug: keep its traceback, but not exit status 1
        traceback.print_exc()
        print(f"error: crashed ({type(exc).__name__}: {exc}); this is a bug, please report it with the "
              "traceback above", file=sys.stderr, flush=True)
        raise SystemExit(EXIT_SETUP) from None
