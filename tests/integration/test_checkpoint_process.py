"""A checkpoint of the reference run loads with ``weights_only=True`` in a fresh interpreter and predicts
what this process predicts from its state dict."""

from __future__ import annotations

import json
import math

import torch

from helpers import REPO, run_code
from src.models.module import GraspModule


def test_checkpoint_loads_weights_only_in_a_fresh_process(full_run, tmp_path):
    run_dir, record, _ = full_run
    ckpt = run_dir / "checkpoints" / "best.ckpt"
    assert ckpt.is_file()
    # this process's prediction for a fixed input, from the checkpoint's state dict
    state = torch.load(ckpt, map_location="cpu", weights_only=True)
    m = GraspModule(**state["hyper_parameters"])
    m.load_state_dict(state["state_dict"])
    m.eval()
    torch.manual_seed(123)
    x = torch.rand(2, 3, 64, 64) * 2 - 1
    torch.save(x, tmp_path / "x.pt")
    with torch.no_grad():
        expected = m(x).tolist()
    code = f"""
import json, torch
from src.models.module import GraspModule
m = GraspModule.load_from_checkpoint({str(ckpt)!r}, map_location="cpu", weights_only=True)
m.eval()
x = torch.load({str(tmp_path / 'x.pt')!r}, weights_only=True)
with torch.no_grad():
    y = m(x)
print(json.dumps({{"y": y.tolist(), "backbone": m.hparams.backbone}}))
"""
    out = run_code(code, cwd=REPO, timeout=180)
    assert out.returncode == 0, out.stderr[-3000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["backbone"] == "alexnet"
    assert all(math.isfinite(v) for row in got["y"] for v in row)
    assert torch.allclose(torch.tensor(got["y"]), torch.tensor(expected), atol=1e-5)
