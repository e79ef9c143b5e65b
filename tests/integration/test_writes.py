"""Every output goes through one atomic writer (issue #21, bug 3): an OS error is one ``error:`` line
naming the path (exit status 2), a group of files is written all or none, and nothing half-written or
temporary stays. Exit status 1 keeps one meaning (some inputs failed): a crash exits 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import REPO, cli_env, run_module
from helpers import make_checkpoint


def _files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_a_path_under_a_file_is_one_error_naming_it(tmp_path):
    from src.errors import OutputError
    from src.utils import atomic_write_bytes

    (tmp_path / "plain").write_text("x")
    target = tmp_path / "plain" / "sub" / "out.json"
    with pytest.raises(OutputError) as info:
        atomic_write_bytes(target, b"{}")
    assert str(info.value).startswith(f"cannot write {target}: a part of the path is a file, not a folder; ")
    assert _files(tmp_path) == ["plain"]


def test_a_folder_as_the_target_is_named_a_folder_and_kept(tmp_path):
    from src.errors import OutputError
    from src.utils import atomic_write_bytes

    (tmp_path / "model.pt").mkdir()
    (tmp_path / "model.pt" / "keep").write_text("mine")
    with pytest.raises(OutputError, match=r"model\.pt: it is a folder; name a file"):
        atomic_write_bytes(tmp_path / "model.pt", b"weights")
    assert (tmp_path / "model.pt" / "keep").read_text() == "mine"
    assert _files(tmp_path) == ["model.pt", "model.pt/keep"]


WRITE_UNDER_LIMIT = """
import resource, sys
from pathlib import Path
from src.errors import OutputError
from src.utils import atomic_write_many
resource.setrlimit(resource.RLIMIT_FSIZE, (4096, resource.RLIM_INFINITY))   # ulimit -f: 4 KiB a file
out = Path(sys.argv[1])
try:
    atomic_write_many({out / "small.csv": b"new small", out / "big.png": b"x" * 10000})
except OutputError as exc:
    print(exc)
"""


def test_a_group_that_cannot_be_written_whole_replaces_nothing(tmp_path):
    # the file-size limit of a full disk: the second file fails, so the first must not be replaced either
    (tmp_path / "small.csv").write_text("old small")
    p = subprocess.run([sys.executable, "-c", WRITE_UNDER_LIMIT, str(tmp_path)], cwd=REPO, env=cli_env(),
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith(f"cannot write {tmp_path / 'big.png'}: the file is larger than this process may "
                               "write (ulimit -f)")
    assert (tmp_path / "small.csv").read_text() == "old small"
    assert _files(tmp_path) == ["small.csv"]          # no temporary file left


def test_a_group_is_written_whole_with_the_usual_permissions(tmp_path):
    import os

    from src.utils import atomic_write_many

    atomic_write_many({tmp_path / "a" / "x.txt": b"1", tmp_path / "y.bin": b"\x00\x01"})
    assert (tmp_path / "a" / "x.txt").read_bytes() == b"1" and (tmp_path / "y.bin").read_bytes() == b"\x00\x01"
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "y.bin").stat().st_mode & 0o777 == 0o666 & ~umask
    assert _files(tmp_path) == ["a", "a/x.txt", "y.bin"]


def test_a_crash_exits_2_with_its_traceback(capsys):
    from src.errors import run_or_exit

    def broken():
        raise ZeroDivisionError("division by zero")

    with pytest.raises(SystemExit) as info:
        run_or_exit(broken)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and err.strip().splitlines()[-1].startswith(
        "error: crashed (ZeroDivisionError: division by zero); this is a bug")


def _cli(module: str, args: list[str], cwd: Path, limit: int | None = None) -> subprocess.CompletedProcess:
    return run_module(module, args, cwd=cwd, timeout=180, file_size_limit=limit)


def _one_error(p: subprocess.CompletedProcess, path: Path, reason: str) -> None:
    assert p.returncode == 2, p.stdout + p.stderr
    assert "Traceback" not in p.stderr
    last = p.stderr.strip().splitlines()[-1]
    assert last.startswith("error: ") and str(path) in last and reason in last


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    import cv2
    import numpy as np

    d = tmp_path_factory.mktemp("writes")
    rgb = np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8)
    cv2.imwrite(str(d / "scene.png"), rgb)
    np.save(d / "depth.npy", np.full((120, 160), 0.7, np.float32))
    return {"ckpt": make_checkpoint(d / "model.ckpt", depth="none"), "rgb": d / "scene.png",
            "depth": d / "depth.npy", "dir": d}


def test_predict_into_an_unwritable_out_is_a_setting_exit_2_before_any_frame(scene, tmp_path):
    (tmp_path / "plain").write_text("x")
    out = tmp_path / "plain" / "out"
    p = _cli("src.predict", [f"ckpt={scene['ckpt']}", f"rgb={scene['rgb']}", f"depth={scene['depth']}", f"out={out}",
                          "crop_center=image"], tmp_path)
    _one_error(p, out, "cannot write")
    assert "a part of the path is a file, not a folder" in p.stderr
    assert "failed" not in p.stderr.replace("nothing was half-written", "")     # not counted as a failed frame


def test_predict_on_a_full_disk_leaves_no_half_outputs(scene, tmp_path):
    out = tmp_path / "out"
    # 32 KiB a file: the probe and the JSON fit, the overlay PNG does not
    p = _cli("src.predict", [f"ckpt={scene['ckpt']}", f"rgb={scene['rgb']}", f"depth={scene['depth']}", f"out={out}",
                          "crop_center=image"], tmp_path, 32768)
    assert p.returncode == 2, p.stdout + p.stderr
    assert "scene_grasp.png: the file is larger than this process may write" in p.stderr
    assert "Traceback" not in p.stderr
    assert _files(out) == []                  # neither the PNG nor its JSON, no temporary file


def test_export_onto_an_existing_folder_is_one_error(scene, tmp_path):
    (tmp_path / "target").mkdir()
    p = _cli("src.export", [f"ckpt={scene['ckpt']}", f"out={tmp_path / 'target'}"], tmp_path)
    _one_error(p, tmp_path / "target", "it is a folder; name a file")
    assert _files(tmp_path) == ["target"]


def test_report_into_a_file_is_one_error(tmp_path):
    sweep = tmp_path / "sweep" / "0_seed=1"
    sweep.mkdir(parents=True)
    (sweep / "metrics.json").write_text(json.dumps({"status": "completed", "metrics": {"val/acc": 0.5}}))
    (tmp_path / "plain").write_text("x")
    p = _cli("src.report", [str(tmp_path / "sweep"), "--out", str(tmp_path / "plain"), "--no-plots"], tmp_path)
    _one_error(p, tmp_path / "plain" / "report", "a part of the path is a file, not a folder")
    assert (tmp_path / "plain").read_text() == "x"


def test_an_unwritable_checkpoint_folder_is_one_error_before_training(synth_root, tmp_path):
    """Issue #21: it ended in a misleading "best.ckpt does not exist" after the whole training."""
    from helpers import compose_cfg, tiny_overrides
    from src.errors import OutputError
    from src.train import train

    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoints").write_text("a file where the checkpoint folder goes")
    with pytest.raises(OutputError) as info:
        train(compose_cfg(tiny_overrides(synth_root), run))
    message = str(info.value)
    assert message.startswith(f"checkpoint folder (callbacks.checkpoint.dirpath)={run / 'checkpoints'}: cannot write")
    assert json.loads((run / "metrics.json").read_text())["status"] == "failed"
    assert "epochs" not in json.loads((run / "metrics.json").read_text())          # it never trained
