"""Helpers the tests share (``from helpers import ...``; ``pythonpath`` in ``pyproject.toml`` puts this folder on
the path): the repository's paths, the tiny synthetic set's size, config composition, CLI runs, variant sets,
TensorBoard tags. The fixtures built on them live in ``conftest.py``."""

from __future__ import annotations

import csv
import json
import math
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]

CONF_DIR = REPO / "conf"

#: images in the session's synthetic set (ids 100..131; 100, 110, 120, 130 are point-cloud-only)
N_IMAGES = 32

SYNTH_SEED = 0



def tiny_overrides(root: os.PathLike | str) -> list[str]:
    """Overrides for a seconds-long CPU run on the tiny set (append to change any)."""
    return [
        "backbone=alexnet", "backbone.pretrained=false",
        "data=cornell", f"data.root={root}",
        "view.input_size=64", "view.crop_size=300", "data.batch_size=8", "data.batches_per_epoch=2",
        "view.crop_center=gt",   # the thresholds of the learning tests were measured with the GT-centred crop
        "data.val_batch_size=16", "data.decode_workers=2",
        "trainer.max_epochs=1", "trainer.enable_progress_bar=false", "trainer.accelerator=cpu",
        "logger=none", "callbacks.image_grid.every_n_epochs=0", "cache=off",
    ]


def tiny_dense_overrides(root: os.PathLike | str, net: str = "unet") -> list[str]:
    """:func:`tiny_overrides` for the dense family's network ``net`` trained from scratch (no image backbone)."""
    return [o for o in tiny_overrides(root) if not o.startswith("backbone")] + ["model=dense", f"model/net={net}"]


def compose_cfg(overrides: Sequence[str] = (), run_dir: os.PathLike | str | None = None):
    """``conf/train.yaml`` composed with ``overrides`` (Hydra's compose API), ``run_dir`` set."""
    from hydra import compose, initialize_config_dir
    from omegaconf import open_dict

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="train", overrides=list(overrides))
    if run_dir is not None:
        with open_dict(cfg):
            cfg.run_dir = str(run_dir)
    return cfg


def cli_env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("HYDRA_FULL_ERROR", None)        # it would force a traceback on every error
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def default_signals() -> None:
    """``preexec_fn`` for a child that is sent SIGINT or SIGTERM: their default dispositions. A shell
    starts background jobs with SIGINT ignored, an ignored signal stays ignored across ``exec``, and
    Python then installs no KeyboardInterrupt handler, so a suite run as ``pytest &`` would see the
    child ignore the test's Ctrl-C."""
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)


def train_cli(args: Iterable[str], multirun: bool = False) -> list[str]:
    return [sys.executable, "-m", "src.train", *(["-m"] if multirun else []), *args]


def run_cli(args: Iterable[str], timeout: float = 240, multirun: bool = False) -> subprocess.CompletedProcess:
    """``python -m src.train [args]`` in the repository, output captured."""
    return run_module("src.train", [*(["-m"] if multirun else []), *args], timeout=timeout)


class _Zygote:
    """The fork server of ``tests/zygote.py``, started on first use, with the environment it was started in."""

    def __init__(self) -> None:
        self.env = cli_env()
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__).with_name("zygote.py"))], cwd=REPO,
                                     env=self.env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                     preexec_fn=default_signals)
        ready = json.loads(self.proc.stdout.readline() or "{}")
        if "ready" not in ready:
            raise RuntimeError("the tests' fork server (tests/zygote.py) did not start")

    def run(self, module: str | None, args: list[str], cwd: Path, env: dict, timeout: float,
            merge_stderr: bool, code: str | None = None, fsize: int | None = None) -> subprocess.CompletedProcess:
        import select
        import signal
        import tempfile

        with tempfile.TemporaryDirectory(prefix="zygote-") as tmp:
            out, err = Path(tmp) / "stdout", Path(tmp) / "stderr"
            req = {"module": module, "code": code, "args": args, "cwd": str(cwd), "env": env, "stdout": str(out),
                   "stderr": str(err), "merge": merge_stderr, "fsize": fsize}
            self.proc.stdin.write(json.dumps(req) + "\n")
            self.proc.stdin.flush()
            pid = json.loads(self.proc.stdout.readline())["pid"]
            ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
            if not ready:
                os.kill(pid, signal.SIGKILL)
            rc = json.loads(self.proc.stdout.readline())["rc"]
            stdout = out.read_text(errors="replace") if out.is_file() else ""
            stderr = "" if merge_stderr else (err.read_text(errors="replace") if err.is_file() else "")
        argv = [sys.executable, *(["-m", module] if module is not None else ["-c", code]), *args]
        if not ready:
            raise subprocess.TimeoutExpired(argv, timeout, output=stdout, stderr=stderr)
        return subprocess.CompletedProcess(argv, rc, stdout, stderr)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.stdin.close()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()


_zygote: _Zygote | None = None

#: variables a child may differ in from the fork server's start: pytest's own (``PYTEST_CURRENT_TEST`` changes
#: with every test); any other difference (PYTHONPATH, thread or ISA settings read at import) needs a fresh run
_PER_RUN = ("PYTEST_",)


def _same_start(env: dict, start: dict) -> bool:
    def strip(e: dict) -> dict:
        return {k: v for k, v in e.items() if not k.startswith(_PER_RUN)}
    return strip(env) == strip(start)


def run_module(module: str, args: Sequence[str] = (), cwd: os.PathLike | str = REPO, env: dict | None = None,
               timeout: float = 240, merge_stderr: bool = False,
               file_size_limit: int | None = None) -> subprocess.CompletedProcess:
    """``python -m MODULE ARGS`` with its output captured (stderr into stdout with ``merge_stderr``), as a
    child of the fork server (:mod:`zygote`: the same run without the 6 s of imports), or as a fresh
    interpreter when ``env`` is not the server's (``RECTGRASP_TEST_FORK=0`` makes every run fresh).
    ``file_size_limit``: the largest file, in bytes, the run may write (``RLIMIT_FSIZE``: a full disk, as the
    run sees it; under the fork server the captured output files are capped too, so keep it above the output)."""
    return _run(module, None, args, cwd, env, timeout, merge_stderr, file_size_limit)


def run_code(code: str, cwd: os.PathLike | str = REPO, env: dict | None = None,
             timeout: float = 240) -> subprocess.CompletedProcess:
    """``python -c CODE`` with its output captured, where :func:`run_module` would run it: a process that
    never saw this one's state (its imports, its registrations), without the 6 s of importing torch again."""
    return _run(None, code, (), cwd, env, timeout, False)


def _run(module: str | None, code: str | None, args: Sequence[str], cwd, env: dict | None, timeout: float,
         merge_stderr: bool, fsize: int | None = None) -> subprocess.CompletedProcess:
    global _zygote
    env = cli_env() if env is None else env
    argv = [sys.executable, *(["-m", module] if module is not None else ["-c", code]), *args]
    if os.environ.get("RECTGRASP_TEST_FORK", "1") != "0":
        if _zygote is None:
            import atexit

            _zygote = _Zygote()
            atexit.register(_zygote.close)
        if _same_start(env, _zygote.env):
            return _zygote.run(module, list(args), Path(cwd), env, timeout, merge_stderr, code, fsize)

    def limit() -> None:
        import resource

        resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, resource.RLIM_INFINITY))

    return subprocess.run(argv, cwd=cwd, env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT if merge_stderr else subprocess.PIPE, text=True, timeout=timeout,
                          preexec_fn=limit if fsize is not None else None)


def variant_set(src: Path, dst: Path, skip: Sequence[str] = (), write: dict[str, bytes] | None = None) -> Path:
    """A copy of the set at ``dst`` made of symlinks, without the files named in ``skip``
    (paths relative to the root) and with the files in ``write`` replaced by real files."""
    write = dict(write or {})
    for p in sorted(src.rglob("*")):
        rel = p.relative_to(src).as_posix()
        if p.is_dir() or rel in skip:
            continue
        out = dst / rel
        out.parent.mkdir(parents=True, exist_ok=True)
        if rel in write:
            out.write_bytes(write.pop(rel))
        else:
            out.symlink_to(p)
    for rel, data in write.items():   # new files
        (dst / rel).parent.mkdir(parents=True, exist_ok=True)
        (dst / rel).write_bytes(data)
    return dst


def event_tags(run_dir: Path) -> tuple[dict[str, list], list[str]]:
    """Scalars (tag -> [(step, value)]) and image tags of every TensorBoard event file under ``run_dir``."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    files = sorted(run_dir.rglob("events.out.tfevents.*"))
    scalars: dict[str, list] = {}
    images: list[str] = []
    for f in files:
        acc = EventAccumulator(str(f), size_guidance={"scalars": 0, "images": 0})
        acc.Reload()
        tags = acc.Tags()
        for t in tags.get("scalars", []):
            scalars.setdefault(t, []).extend((e.step, e.value) for e in acc.Scalars(t))
        images.extend(tags.get("images", []))
    return scalars, images


def rmtree(path: Path) -> None:
    shutil.rmtree(path, ignore_errors=True)


def full_run_overrides(root: os.PathLike | str, cache_dir: os.PathLike | str) -> list[str]:
    """The session's reference run: the default pipeline (rotate_zoom, feature cache, TensorBoard,
    image grid, a test part), tiny."""
    return tiny_overrides(root) + [
        "augmentation=rotate_zoom", "cache=auto", f"cache.dir={cache_dir}",
        "logger=tensorboard", "callbacks.image_grid.every_n_epochs=1", "callbacks.image_grid.n=4",
        "data.test_fraction=0.125", "trainer.max_epochs=2",
    ]


def record_of(run_dir: Path) -> dict:
    return json.loads((run_dir / "metrics.json").read_text())


def popen_train(args, multirun: bool = False) -> subprocess.Popen:
    return subprocess.Popen(train_cli(args, multirun), cwd=REPO, env=cli_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=default_signals)


def wait_for(path: Path, proc: subprocess.Popen, timeout: float = 180) -> None:
    deadline = time.time() + timeout
    while not path.exists():
        if proc.poll() is not None:
            raise AssertionError(f"exited ({proc.returncode}) before {path} appeared: {proc.stderr.read()[-3000:]}")
        if time.time() > deadline:
            raise AssertionError(f"{path} did not appear in {timeout} s")
        time.sleep(0.2)


def rgb_only_root(synth_root, dst):
    """The tiny set without any depth file (no d.tiff, no point cloud)."""
    skip = [p.relative_to(synth_root).as_posix() for p in synth_root.rglob("*")
            if p.name.endswith("d.tiff") or (p.suffix == ".txt" and p.stem.startswith("pcd")
                                              and p.stem[3:].isdigit())]
    assert skip, "the tiny set has depth files to leave out"
    return variant_set(synth_root, dst, skip=skip)


# --------------------------------------------------------------------------
# Cornell files written by hand
# --------------------------------------------------------------------------

PCD_HEADER = """\
# .PCD v.7 - Point Cloud Data file format
VERSION .7
FIELDS x y z rgb index
SIZE 4 4 4 4 4
TYPE F F F F U
COUNT 1 1 1 1 1
WIDTH {n}
HEIGHT 1
VIEWPOINT 0 0 0 1 0 0 0
POINTS {n}
DATA ascii
"""


def write_text(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def pcd_text(rows):
    """A Cornell-style ASCII cloud from ``(x, y, z, index)`` rows (rgb made up, as in the real files)."""
    body = "".join(f"{x} {y} {z} 4.2108e+06 {i}\n" for x, y, z, i in rows)
    return PCD_HEADER.format(n=len(rows)) + body


def hand_view_points(points, center, crop, size, angle, zoom):
    """The view transform written out: p' = size / (crop * zoom) * R(angle) (p - c) + size / 2."""
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    p = np.asarray(points, dtype=np.float64) - np.asarray(center, dtype=np.float64)
    return (p @ rot.T) * (size / (crop * zoom)) + size / 2.0


# --------------------------------------------------------------------------
# hand-made checkpoints and in-process prediction
# --------------------------------------------------------------------------

SIZE, CROP = 64, 300
# the hand-placed grasp, in view pixels: (x, y, theta, w, h)
VIEW_GRASP = (16.0, 48.0, math.radians(30.0), 0.3 * SIZE, 0.1 * SIZE)


def make_checkpoint(path: Path, view_grasp=VIEW_GRASP, backbone="alexnet", size=SIZE, depth="blue",
                    logits=None) -> Path:
    """A rectgrasp checkpoint whose head always outputs ``view_grasp`` (last layer: zero weights,
    bias = atanh of the Eq. 6 code), saved as Lightning saves one. With ``logits`` (one per
    hypothesis), ``view_grasp`` lists K grasps and the confidence layer always outputs ``logits``."""
    import lightning

    from src.grasp import encode_grasps
    from src.models.module import GraspModule

    k = 1 if logits is None else len(logits)
    model = GraspModule(backbone=backbone, pretrained=False, head={"hypotheses": k},
                        preprocessing={"input_size": size, "crop_size": CROP, "crop_center": "gt", "depth": depth})
    if view_grasp is not None:
        code = encode_grasps(np.asarray(view_grasp, dtype=np.float64).reshape(k, 5), size).reshape(-1)
        last = model.head.net[-2]
        with torch.no_grad():
            last.weight.zero_()
            last.bias.copy_(torch.from_numpy(np.arctanh(code)).float())
            if logits is not None:
                model.head.confidence.weight.zero_()
                model.head.confidence.bias.copy_(torch.tensor(logits, dtype=torch.float32))
    torch.save({"state_dict": model.state_dict(), "hyper_parameters": dict(model.hparams),
                "pytorch-lightning_version": lightning.__version__, "epoch": 0, "global_step": 0}, path)
    return path


#: three hand-placed view grasps and their confidence logits (sorted by softmax: 1, 0, 2)
K_GRASPS = [VIEW_GRASP, (40.0, 20.0, math.radians(-45.0), 0.25 * SIZE, 0.1 * SIZE),
            (32.0, 32.0, math.radians(10.0), 0.2 * SIZE, 0.15 * SIZE)]
K_LOGITS = [0.5, 2.0, -1.0]


def cfg_of(**kw):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR / "predict"), version_base="1.3"):
        return compose(config_name="predict", overrides=[f"{k}={v}" for k, v in kw.items()])


def predict(capsys, **kw):
    """Run ``python -m src.predict`` in-process; returns (exit code, stdout, stderr)."""
    from src.predict import _main

    try:
        _main(cfg_of(**kw))
        code = 0
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


# --------------------------------------------------------------------------
# sweep folders made by hand (reports)
# --------------------------------------------------------------------------

def read_csv_rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def fake_job(root: Path, num: int, overrides: dict, settings: dict, acc: float | None, status="completed",
             error=None, epochs=3, test_acc=None, metrics_json=True, metrics=None, record=None) -> Path:
    name = f"{num}_" + ",".join(f"{k}={v}" for k, v in overrides.items() if k != "experiment")
    d = root / name
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "overrides.yaml").write_text("".join(f"- {k}={v}\n" for k, v in overrides.items()))
    if not metrics_json:
        return d
    config = {"experiment": None, "backbone": "alexnet", "pretrained": True, "freeze": True, "bn": "eval",
              "pool": "native", "depth": "blue", "augmentation": "rotate_zoom", "output_norm": True,
              "angle": "sincos", "out_activation": "tanh", "seed": 0, "split": "sequential", "fold": 0, "folds": 1,
              "crop_center": "gt", "eval_augment": False, "lr": 5e-4, "max_epochs": 25, "batch_size": 128,
              "batches_per_epoch": 100, **settings}
    rec = {"status": status, "config": config, "wall_time_s": 10.0 + num,
           "data": {"source": "cornell", "root": "/data/cornell", "images": {"train": 796, "val": 89, "test": 0}}}
    if status == "completed":
        rec["metrics"] = {"val/acc": acc, "val/acc_best": min(1.0, acc + 0.01), "val/loss": 0.1, "train/loss": 0.1}
        if test_acc is not None:
            rec["metrics"]["test/acc"] = test_acc
        rec["metrics"].update(metrics or {})
        rec["best_epoch"] = epochs - 1
        rec["history"] = [{"epoch": e, "val/acc": acc * (e + 1) / epochs} for e in range(epochs)]
    else:
        rec["error"] = error
    rec.update(record or {})
    (d / "metrics.json").write_text(json.dumps(rec))
    return d


# ------------------------------------------------------------------ console captures
HYDRA_PREFIX = re.compile(r"^\[\d{4}-\d\d-\d\d [\d:,.]+\]\[[^\]]*\]\[[A-Z]+\] - ")   # [time][logger][LEVEL] -
BARE_LEVEL = re.compile(r"^(DEBUG|INFO|WARNING|ERROR|CRITICAL): ")                   # logging's default format
# progress bars: tqdm's "50%|###  | 1/2 [00:01<00:01, 1.50it/s]", Rich's "Epoch 0/0 ━━━ 2/2 0:00:00 • 2.46it/s"
PROGRESS = re.compile(r"\[\d+:\d+(:\d+)?<|\d(it/s|s/it)|\d+%\||━")
RICH_METRICS = re.compile(r"^ {20,}\S")     # the metrics Rich's bar prints under itself, far indented


def console_lines(text: str) -> list[str]:
    """The messages of a console capture: prefixes removed, progress-bar updates (``\\r``-separated) left out."""
    lines = []
    for raw in re.split(r"[\r\n]+", text):
        line = BARE_LEVEL.sub("", HYDRA_PREFIX.sub("", raw.strip())).strip()
        if line and not PROGRESS.search(line) and not RICH_METRICS.match(raw):
            lines.append(line)
    return lines
