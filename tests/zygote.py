"""A fork server for the tests' command lines: ``python -m src.train ...`` without paying the imports each time.

Importing torch, Lightning (which imports torchmetrics, SciPy's signal module
and torch's compiler stack) and Hydra takes about 6 s of one core, more than
most of the tests' command lines then run. This process imports them once and,
for each request, forks a child that is what ``python -m MODULE ARGS`` would be
from there on: its own working folder, environment, argv, default signal
handlers, stdin from ``/dev/null``, stdout and stderr into files, the module
run as ``__main__`` by :mod:`runpy`, and the exit status a fresh interpreter
would give (SystemExit's code; 1 after an uncaught exception's traceback).
Nothing is run in this process itself before forking (no torch operation, so
no OpenMP pool a child could inherit half-made).

Requests and replies are JSON lines on stdin / stdout. A request names a
module (``python -m``) or carries the code of ``python -c`` (``"module": null``),
and may cap the size of the files the run writes (``"fsize"``: ``RLIMIT_FSIZE``,
which caps the child's stdout and stderr files as well).
The clients are :func:`helpers.run_module` and :func:`helpers.run_code`; tests that need a real fresh interpreter (a
checkpoint loaded without the repository, signal races) start their own.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import traceback


def _child(req: dict) -> int:
    os.chdir(req["cwd"])
    os.environ.clear()
    os.environ.update(req["env"])
    signal.signal(signal.SIGINT, signal.default_int_handler)    # a fresh interpreter's dispositions
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    out = os.open(req["stdout"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(out, 1)
    os.dup2(out if req["merge"] else os.open(req["stderr"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644), 2)
    sys.stdin = open(0, "r", closefd=False)
    sys.stdout = open(1, "w", buffering=1, closefd=False)
    sys.stderr = open(2, "w", buffering=1, closefd=False)
    if req.get("fsize") is not None:      # the largest file the run may write (its own output files too)
        import resource

        resource.setrlimit(resource.RLIMIT_FSIZE, (req["fsize"], resource.RLIM_INFINITY))
    import runpy

    module, args = req["module"], req["args"]
    sys.argv = [module, *args] if module is not None else ["-c", *args]
    sys.path[0] = req["cwd"] if module is not None else ""      # what ``python -m`` / ``python -c`` put first
    try:
        if module is not None:
            runpy.run_module(module, run_name="__main__", alter_sys=True)
        else:
            exec(compile(req["code"], "<string>", "exec"), {"__name__": "__main__", "__builtins__": __builtins__})
        code = 0
    except SystemExit as e:
        if e.code is None:
            code = 0
        elif isinstance(e.code, int):
            code = e.code
        else:
            print(e.code, file=sys.stderr)
            code = 1
    except BaseException:
        traceback.print_exc()
        code = 1
    return code


def _finish(code: int) -> None:
    """End the child as the interpreter would: exit handlers, flushed streams, then the status."""
    import atexit
    import logging

    try:
        atexit._run_exitfuncs()
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(code & 0xFF)


def serve() -> None:
    import gc

    import cv2  # noqa: F401
    import hydra  # noqa: F401
    import lightning  # noqa: F401
    import shapely  # noqa: F401
    import torchvision  # noqa: F401

    # the imports' objects live as long as the server: out of the collector's reach, every full collection in a
    # child (a run's end collects, src.record) skips their ~0.5M objects (0.3 s each time on a 2-core EPYC), and
    # the children's pages stay shared (a collection writes the header of every object it scans)
    gc.collect()
    gc.freeze()

    reply = sys.stdout
    print(json.dumps({"ready": os.getpid()}), file=reply, flush=True)
    for line in sys.stdin:
        req = json.loads(line)
        pid = os.fork()
        if pid == 0:
            try:
                code = _child(req)
            except BaseException:
                traceback.print_exc()
                code = 1
            _finish(code)
        print(json.dumps({"pid": pid}), file=reply, flush=True)
        _, status = os.waitpid(pid, 0)
        rc = -os.WTERMSIG(status) if os.WIFSIGNALED(status) else os.WEXITSTATUS(status)
        print(json.dumps({"rc": rc}), file=reply, flush=True)


if __name__ == "__main__":
    serve()
