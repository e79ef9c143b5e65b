"""The errors a user can cause and fix.

Every one derives from :class:`RectgraspError`; the command-line tools catch
that one base and print its message as a single ``error:`` line (exit status
2), without a traceback. A message says what is wrong, where (the file or the
config key) and what to do. The subclasses only group the messages by where
they come from; code that needs to tell them apart catches the subclass.

Anything else that escapes is a bug and keeps its traceback.
"""

from __future__ import annotations


class RectgraspError(Exception):
    """A mistake the user can fix; the message says what, where and how."""


class ConfigError(RectgraspError, ValueError):
    """A configuration value that cannot work; the message names the key."""


class DataError(RectgraspError, ValueError):
    """A data file or data set that cannot be read as asked; the message names the file."""


class CheckpointError(RectgraspError, ValueError):
    """A checkpoint that is missing, unreadable or not a rectgrasp one; the message names the file."""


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


def run_or_exit(fn, *args, **kwargs):
    """``fn(*args, **kwargs)``; a user error becomes one ``error:`` line on stderr and exit status 2."""
    import sys

    try:
        return fn(*args, **kwargs)
    except USER_ERRORS as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        raise SystemExit(2) from None
