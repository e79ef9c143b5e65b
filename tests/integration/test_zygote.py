"""The tests' fork server (tests/zygote.py) runs a command line as a fresh interpreter would."""

from __future__ import annotations

from helpers import run_module, tiny_overrides


def test_a_forked_run_matches_a_fresh_interpreter(monkeypatch, synth_root, tmp_path):
    args = tiny_overrides(synth_root) + ["data.batch_size=0", f"hydra.run.dir={tmp_path / 'run'}"]
    forked = run_module("src.train", args)
    monkeypatch.setenv("RECTGRASP_TEST_FORK", "0")
    fresh = run_module("src.train", args)
    assert forked.returncode == fresh.returncode == 2
    last = [p.stderr.strip().splitlines()[-1] for p in (forked, fresh)]
    assert last[0] == last[1] == "error: data.batch_size must be a positive integer, got 0"
    # its own working folder and environment, stdout and stderr apart, stdin empty, SystemExit's code
    monkeypatch.delenv("RECTGRASP_TEST_FORK")
    code = ("import os, sys; print(os.getcwd(), os.environ.get('PYTEST_CURRENT_TEST', '')[:5]); "
            "print('err', file=sys.stderr); print(repr(sys.stdin.read())); sys.exit(3)")
    (tmp_path / "probe.py").write_text(code)
    p = run_module("probe", [], cwd=tmp_path)
    assert p.returncode == 3 and p.stderr == "err\n"
    assert p.stdout.splitlines() == [f"{tmp_path} tests", "''"]


def test_forked_code_sees_what_python_c_sees(monkeypatch, tmp_path):
    """``run_code`` (the fork server's ``python -c``): argv, the import path's first entry, ``__name__``, the
    working folder, an uncaught exception's status and traceback, the same as a fresh ``python -c``."""
    from helpers import run_code

    (tmp_path / "local_module.py").write_text("VALUE = 7\n")      # found through sys.path[0] == '' (the cwd)
    code = ("import os, sys, local_module; print(sys.argv, repr(sys.path[0]), __name__, os.getcwd(), "
            "local_module.VALUE); raise ValueError('boom')")
    forked = run_code(code, cwd=tmp_path)
    monkeypatch.setenv("RECTGRASP_TEST_FORK", "0")
    fresh = run_code(code, cwd=tmp_path)
    assert forked.returncode == fresh.returncode == 1
    assert forked.stdout == fresh.stdout == f"['-c'] '' __main__ {tmp_path} 7\n"
    for p in (forked, fresh):
        assert p.stderr.startswith("Traceback") and p.stderr.strip().endswith("ValueError: boom")
