"""src.export: the exported model (preprocessing included) matches the Lightning model + Python
preprocessing, and loads with neither this repository nor pickle."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest
import torch

from helpers import REPO, make_checkpoint, run_module

# the exported model runs the Python pipeline's own view functions (src.data.viewops): its input and raw
# outputs agree to float rounding; the rectangles within these bounds (a near-tie of two peaks may swap)
XY_PX, ANGLE_DEG, WH_PX, RAW_ATOL, VIEW_ATOL = 1.0, 1.0, 1.0, 1e-5, 1e-5


def frames(ids=(101, 112), holes=False):
    """Synthetic 640 x 480 frames; ``holes``: with a block of NaN, a stripe of zeros and specks beyond 20 m
    punched into the depth, as a real camera's frame has."""
    from src.data.synthetic import render

    for i in ids:
        sc = render(i, 0)
        dep = sc.depth.astype(np.float32)
        if holes:
            dep[150:260, 250:400] = np.nan
            dep[:, :12] = 0.0
            dep[np.random.default_rng(i).random(dep.shape) < 0.01] = 50.0
        yield sc.rgb, dep


def random_model(backbone: str, size: int, depth: str = "blue", seed: int = 0, border: str = "replicate"):
    from src.models.module import GraspModule

    torch.manual_seed(seed)
    return GraspModule(backbone=backbone, pretrained=False, input_size=size, in_channels=4 if depth == "rgbd4" else 3,
                       preprocessing={"input_size": size, "crop_size": 300, "crop_center": "gt",
                                      "depth": depth, "border": border}).eval()


def close(got, ref):
    from src.grasp import angle_difference

    assert np.hypot(*(got[:2] - ref[:2])) < XY_PX, (got, ref)
    assert np.degrees(angle_difference(got[2], ref[2])) < ANGLE_DEG, (got, ref)
    assert np.abs(got[3:] - ref[3:]).max() < WH_PX, (got, ref)


@pytest.mark.parametrize("backbone,size,depth,border", [("alexnet", 64, "blue", "replicate"),
                                                         ("efficientnet_lite0", 96, "rgbd4", "replicate"),
                                                         ("alexnet", 64, "only", "replicate"),
                                                         ("alexnet", 64, "blue", "constant")])
def test_scripted_export_matches_python_pipeline(backbone, size, depth, border):
    from src.export import build_export, python_reference

    model = random_model(backbone, size, depth, border=border)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        exported = torch.jit.script(build_export(model))
    from src.data.io import fill_depth_holes

    rng = np.random.default_rng(0)
    for holes in (False, True):
        for rgb, dep in frames(holes=holes):
            assert holes == bool(np.isnan(dep).any())
            filled = fill_depth_holes(dep, "unused")[0]     # what every reader of depth files gives
            for center in ((320.0, 240.0), tuple(rng.uniform([60, 40], [580, 440]))):  # crops over the border
                c = torch.tensor(center, dtype=torch.float32)
                center = tuple(c.double().tolist())      # the float32 centre the exported model is given
                with torch.no_grad():
                    x = exported.preprocess(torch.from_numpy(rgb), torch.from_numpy(dep), c)[0].numpy()
                    raw = exported.raw_outputs(torch.from_numpy(rgb), torch.from_numpy(dep), c).numpy()
                    grasps, scores = exported(torch.from_numpy(rgb), torch.from_numpy(dep), c)
                # the view: the exported graph against the reader's filled depth through View.make
                np.testing.assert_allclose(x, model.view.make(rgb, filled, None, center)[0], atol=VIEW_ATOL)
                ref_raw, ref = python_reference(model, rgb, dep, center)     # the Detector fills the holes
                np.testing.assert_allclose(raw, ref_raw, atol=RAW_ATOL)
                assert grasps.shape == (1, 5) and scores.shape == (1,) and float(scores[0]) == 1.0
                close(grasps.numpy().astype(np.float64)[0], ref[0])


def test_cli_export_loads_without_repo_or_pickle(tmp_path):
    ckpt = make_checkpoint(tmp_path / "m.ckpt", view_grasp=None)
    out = tmp_path / "model.pt"
    p = run_module("src.export", [f"ckpt={ckpt}", f"out={out}"], cwd=tmp_path, timeout=180)
    assert p.returncode == 0, p.stderr
    assert "exported torchscript" in p.stdout and out.is_file()
    rgb, dep = next(frames((103,)))
    np.save(tmp_path / "rgb.npy", rgb), np.save(tmp_path / "depth.npy", dep)
    code = textwrap.dedent(f"""
        import json, sys
        sys.modules["src"] = None         # this repository cannot be imported (it is installed editable here)
        import numpy as np, torch
        extra = {{"rectgrasp.json": ""}}
        m = torch.jit.load({str(out)!r}, _extra_files=extra)
        rgb, depth = np.load("rgb.npy"), np.load("depth.npy")
        grasps, scores = m(torch.from_numpy(rgb), torch.from_numpy(depth), torch.tensor([300.0, 200.0]))
        print(json.dumps({{"grasp": grasps[0].tolist(), "src": any(k.startswith("src.") for k in sys.modules),
                          "meta": json.loads(extra["rectgrasp.json"])["preprocessing"]}}))
    """)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout.strip().splitlines()[-1])
    assert res["src"] is False and res["meta"]["input_size"] == 64
    from src.export import python_reference
    from src.inference import load_model
    _, ref = python_reference(load_model(ckpt), rgb, dep, (300.0, 200.0))
    close(np.array(res["grasp"]), ref[0])


def test_bad_format_and_checkpoint(tmp_path, capsys):
    from hydra import compose, initialize_config_dir

    from src.export import _main

    (tmp_path / "bad.ckpt").write_bytes(b"nope")
    for ov, words in ((["format=tflite"], "format must be"), ([], "not a readable PyTorch checkpoint")):
        with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
            cfg = compose(config_name="export", overrides=[f"ckpt={tmp_path / 'bad.ckpt'}",
                                                           f"out={tmp_path / 'o.pt'}", *ov])
        with pytest.raises(SystemExit):
            _main(cfg)
        assert words in capsys.readouterr().err
    assert not (tmp_path / "o.pt").exists()


def test_onnx_export_matches_at_any_image_size(tmp_path):
    pytest.importorskip("onnx")
    ort = pytest.importorskip("onnxruntime")
    from src.export import export_onnx, python_reference

    model = random_model("alexnet", 224)                 # AlexNet's native 6x6 pooling needs 224 in ONNX
    out = export_onnx(model, tmp_path / "m.onnx")
    sess = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    rgb, dep = next(frames((104,), holes=True))     # the hole filling's pyramid, unrolled, at both sizes
    for h, w, center in ((480, 640, (320.0, 240.0)), (300, 400, (150.0, 120.0))):
        r, d = np.ascontiguousarray(rgb[:h, :w]), np.ascontiguousarray(dep[:h, :w])
        got = sess.run(None, {"rgb": r, "depth": d, "center": np.array(center, np.float32)})[0]
        close(got.astype(np.float64)[0], python_reference(model, r, d, center)[1][0])


@pytest.mark.parametrize("rank", ["smoothed", "raw"])
def test_dense_onnx_export_matches_the_python_decoding(tmp_path, rank):
    """The dense decoding (separable smoothing, the running-max peak filter, top-k by either ranking) exports
    to ONNX and gives the Python path's rectangles, at two image sizes. The network is replaced by one that
    answers the maps of two known rectangles, so the peaks are distinct (a random network's are near-ties)."""
    pytest.importorskip("onnx")
    ort = pytest.importorskip("onnxruntime")
    from src.data.view import View
    from src.export import export_onnx, python_reference
    from src.maps import rasterise
    from src.models.dense import DenseGraspModule

    class KnownMaps(torch.nn.Module):
        def __init__(self):
            super().__init__()
            rects = torch.tensor([[[20.0, 22.0, 0.5, 24.0, 10.0], [46.0, 40.0, -1.0, 14.0, 6.0]]])
            t = rasterise(rects, 64)
            # a bump at each centre: one clear maximum per rectangle, no plateau for two runtimes to
            # break a tie differently (one map pixel is ~4.7 image pixels here); the second bump lower, so that
            # the raw quality at the two peaks (rank=raw) differs too
            yy, xx = torch.meshgrid(torch.arange(64.0), torch.arange(64.0), indexing="ij")
            bump = torch.stack([a * torch.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / 32.0)
                                for a, (cx, cy) in zip((1.0, 0.8), rects[0, :, :2].tolist())]).amax(0)
            q = (t["quality"] * (0.6 + 0.4 * bump)).clamp(0.02, 0.98)
            self.register_buffer("raw", torch.stack([torch.log(q / (1 - q)), t["cos2"], t["sin2"], t["width"]], 1))

        def forward(self, x):
            return self.raw.expand(x.shape[0], -1, -1, -1) + 0.0 * x.mean()

    # angle and width by the quality-weighted vote (decode.angle_sigma), which the graph must carry too
    model = DenseGraspModule(net="ggcnn", backbone_autocast="off", decode={"angle_sigma": 2.0, "rank": rank},
                             preprocessing=View(64, 300, "image", "rgbd4").to_dict()).eval()
    model.net = KnownMaps()
    sess = ort.InferenceSession(str(export_onnx(model, tmp_path / "d.onnx")), providers=["CPUExecutionProvider"])
    rgb, dep = next(frames((104,)))
    for h, w in ((480, 640), (300, 400)):
        r, d = np.ascontiguousarray(rgb[:h, :w]), np.ascontiguousarray(dep[:h, :w])
        center = (w / 2, h / 2)
        grasps, scores = sess.run(None, {"rgb": r, "depth": d, "center": np.array(center, np.float32)})
        ref = python_reference(model, r, d, center)[1]
        found = np.isfinite(ref).all(1)
        assert grasps.shape == ref.shape == (5, 5) and 1 <= found.sum() < 5     # 5 peaks asked, fewer exist
        assert np.array_equal(np.isnan(grasps).any(1), ~found) and scores[0] > scores[1]
        for g, want in zip(grasps[found].astype(np.float64), ref[found]):
            close(g, want)


def test_the_scripted_model_refuses_inputs_it_would_read_wrongly():
    """Issue #21: a float RGB in 0-1 was min-max scaled like 0-255 RGB and gave another grasp silently. The
    scripted model raises, naming the input; uint8 RGB and float depth still pass."""
    import io as _io

    from src.export import build_export

    model = random_model("alexnet", 64)
    buf = _io.BytesIO()
    torch.jit.save(torch.jit.script(build_export(model)), buf)
    buf.seek(0)
    m = torch.jit.load(buf)
    rgb, dep = next(frames((103,)))
    rgb, dep, c = torch.from_numpy(rgb), torch.from_numpy(dep), torch.tensor([300.0, 200.0])
    grasps, _ = m(rgb, dep, c)
    assert torch.isfinite(grasps).all()
    bad = [((rgb.float() / 255, dep, c), "rgb must be uint8, 0-255"),
           ((rgb[..., :2], dep, c), "rgb must be an H x W x 3 tensor"),
           ((rgb, dep[:-1], c), "depth must be an H x W tensor of the rgb's size"),
           ((rgb, (dep * 1000).to(torch.int32), c), "depth must be float metres"),
           ((rgb, dep, torch.tensor([1.0, 2.0, 3.0])), "center must hold two numbers")]
    for args, words in bad:
        with pytest.raises(Exception, match=re.escape(words)):
            m(*args)
