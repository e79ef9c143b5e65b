"""src.predict and src.data.centers: original-pixel outputs, pairing, label-free centres, bad inputs."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import warnings
from pathlib import Path

import cv2
import lightning
import numpy as np
import pytest
import torch

from helpers import CONF_DIR, cli_env, default_signals, run_module

SIZE, CROP = 64, 300
# the hand-placed grasp, in view pixels: (x, y, theta, w, h)
VIEW_GRASP = (16.0, 48.0, math.radians(30.0), 0.3 * SIZE, 0.1 * SIZE)


def make_checkpoint(path: Path, view_grasp=VIEW_GRASP, backbone="alexnet", size=SIZE, depth="blue",
                    logits=None) -> Path:
    """A rectgrasp checkpoint whose head always outputs ``view_grasp`` (last layer: zero weights,
    bias = atanh of the Eq. 6 code), saved as Lightning saves one. With ``logits`` (one per
    hypothesis), ``view_grasp`` lists K grasps and the confidence layer always outputs ``logits``."""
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


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A synthetic scene as a user would have it: RGB PNG, depth as float tiff / 16-bit PNG / .npy."""
    from src.data.synthetic import render

    d = tmp_path_factory.mktemp("predict_in")
    sc = render(105, 0)
    cv2.imwrite(str(d / "scene.png"), cv2.cvtColor(sc.rgb, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(d / "scene.tiff"), sc.depth.astype(np.float32))
    cv2.imwrite(str(d / "scene_mm.png"), np.round(sc.depth * 1000).astype(np.uint16))
    np.save(d / "scene.npy", sc.depth.astype(np.float32))
    ckpt = make_checkpoint(d / "hand.ckpt")
    return {"dir": d, "rgb": d / "scene.png", "tiff": d / "scene.tiff", "png16": d / "scene_mm.png",
            "npy": d / "scene.npy", "ckpt": ckpt, "scene": sc}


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


def test_json_corners_map_back_to_the_original_image(files, tmp_path, capsys):
    from src.grasp import grasps_to_corners, invert, transform_points, view_matrix

    cx, cy = 200.0, 150.0
    code, out, err = predict(capsys, ckpt=files["ckpt"], rgb=files["rgb"], depth=files["tiff"], out=tmp_path,
                             crop_center="point", point=f"[{cx},{cy}]")
    assert code == 0, err
    rec = json.loads((tmp_path / "scene_grasp.json").read_text())
    # by hand: the view is the 300 px square around (cx, cy) scaled by 64/300, no rotation
    k = CROP / SIZE
    x, y, theta, w, h = VIEW_GRASP
    expect = (cx - CROP / 2 + x * k, cy - CROP / 2 + y * k, theta, w * k, h * k)
    g = rec["grasp"]
    np.testing.assert_allclose([g["x"], g["y"], g["theta_rad"], g["w"], g["h"]], expect, atol=1e-3)
    assert g["theta_deg"] == pytest.approx(30.0, abs=1e-3)
    # the corners, independently through the geometry module: view corners through the inverse view
    m = view_matrix((cx, cy), CROP, SIZE)
    corners = transform_points(grasps_to_corners(np.array(VIEW_GRASP)), invert(m))
    np.testing.assert_allclose(rec["corners"], corners, atol=1e-3)
    np.testing.assert_allclose(rec["corners"], grasps_to_corners(np.array(expect)), atol=1e-3)
    np.testing.assert_allclose(rec["view"]["matrix_image_to_view"], m, atol=1e-9)
    assert rec["crop_center"]["method"] == "point" and rec["crop_center"]["x"] == cx
    assert set(rec["latency_ms"]) >= {"preprocess", "forward", "decode", "total"}
    assert rec["image_size"] == {"width": 640, "height": 480}
    png = cv2.imread(str(tmp_path / "scene_grasp.png"))
    assert png.shape == (480, 640, 3)
    assert "scene_grasp.json" in out


def test_depth_formats_agree_and_depth_centre(files, tmp_path, capsys):
    recs = {}
    for name in ("tiff", "png16", "npy"):
        code, _, err = predict(capsys, ckpt=files["ckpt"], rgb=files["rgb"], depth=files[name],
                               out=tmp_path / name, crop_center="depth")
        assert code == 0, err
        recs[name] = json.loads((tmp_path / name / "scene_grasp.json").read_text())
    c = [np.array([r["crop_center"]["x"], r["crop_center"]["y"]]) for r in recs.values()]
    assert recs["tiff"]["crop_center"]["method"] == "depth"
    assert np.abs(c[0] - c[1]).max() < 1.0 and np.abs(c[0] - c[2]).max() < 1e-6   # mm rounding only
    mask = files["scene"].mask
    ys, xs = np.nonzero(mask)
    assert np.hypot(c[0][0] - xs.mean(), c[0][1] - ys.mean()) < 3.0


def test_pairing_rules(tmp_path):
    from src.predict import PredictError, pair_inputs

    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    for stem in ("pcd0100", "pcd0101"):
        (a / f"{stem}r.png").write_bytes(b"x")
        (a / f"{stem}d.tiff").write_bytes(b"x")
    pairs, unmatched = pair_inputs(str(a), None)
    assert [(r.name, d.name) for r, d in pairs] == [("pcd0100r.png", "pcd0100d.tiff"),
                                                    ("pcd0101r.png", "pcd0101d.tiff")] and unmatched == []
    assert len(pair_inputs(str(a / "*r.png"), None)[0]) == 2
    assert pair_inputs(str(a / "pcd0100r.png"), None)[0][0][1].name == "pcd0100d.tiff"
    (a / "pcd0102r.png").write_bytes(b"x")              # no depth beside it: reported, the others go on
    pairs, unmatched = pair_inputs(str(a), None)
    assert len(pairs) == 2 and len(unmatched) == 1 and "pcd0102r.png" in unmatched[0]
    (b / "x.png").write_bytes(b"x"), (b / "y.png").write_bytes(b"x")
    (tmp_path / "depth").mkdir()
    (tmp_path / "depth" / "x.npy").write_bytes(b"x")
    pairs, unmatched = pair_inputs(str(b), str(tmp_path / "depth"))
    assert [(r.name, d.name) for r, d in pairs] == [("x.png", "x.npy")]
    assert len(unmatched) == 1 and "y.png" in unmatched[0]
    (tmp_path / "depth" / "y.tiff").write_bytes(b"x")
    pairs, unmatched = pair_inputs(str(b), str(tmp_path / "depth"))
    assert [(r.name, d.name) for r, d in pairs] == [("x.png", "x.npy"), ("y.png", "y.tiff")] and unmatched == []
    with pytest.raises(PredictError, match="no depth given"):
        pair_inputs(str(b / "x.png"), None)


def test_bad_inputs_are_clear_errors_and_write_nothing(files, tmp_path, capsys):
    d = tmp_path
    sc = files["scene"]
    cv2.imwrite(str(d / "small.tiff"), sc.depth[:240, :320].astype(np.float32))
    np.save(d / "nan.npy", np.full((480, 640), np.nan, np.float32))
    (d / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n not really")
    (d / "broken.tiff").write_bytes(b"II*\x00garbage")
    (d / "corrupt.ckpt").write_bytes(b"PK\x03\x04 this is no checkpoint" * 10)
    torch.save({"state_dict": {"fc.weight": torch.zeros(2)}, "hyper_parameters": {"lr": 1.0}}, d / "other.ckpt")
    torch.save({"weight": torch.zeros(3)}, d / "plain.pt")
    ok = {"ckpt": files["ckpt"], "rgb": files["rgb"], "depth": files["tiff"]}
    # (change, words in the error, exit status): 1 when an image failed (the others would go on),
    # 2 when the run cannot start (checkpoint, settings)
    cases = [
        (dict(depth=d / "small.tiff"), ["small.tiff", "640x480", "320x240"], 1),
        (dict(rgb=d / "broken.png"), ["broken.png", "cannot be decoded"], 1),
        (dict(rgb=d / "missing.png"), ["missing.png", "does not exist"], 2),
        (dict(depth=d / "broken.tiff"), ["broken.tiff", "cannot be decoded"], 1),
        (dict(depth=d / "nan.npy"), ["nan.npy", "no valid pixel"], 1),
        (dict(ckpt=d / "corrupt.ckpt"), ["corrupt.ckpt", "not a readable PyTorch checkpoint"], 2),
        (dict(ckpt=d / "other.ckpt"), ["other.ckpt", "not a rectgrasp"], 2),
        (dict(ckpt=d / "plain.pt"), ["plain.pt", "not a Lightning checkpoint"], 2),
        (dict(ckpt=d / "nope.ckpt"), ["nope.ckpt", "does not exist"], 2),
        (dict(crop_center="point"), ["point=[x,y]"], 2),
        (dict(crop_center="point", point="[900,10]"), ["outside"], 1),
        # issue #21: settings no image can fix are refused once, as settings (exit 2), not per image
        (dict(crop_center="point", point="[10]"), ["point must be [x, y]"], 2),
        (dict(crop_center="point", point="[-5,10]"), ["point must be [x, y]"], 2),
        (dict(depth_scale="0"), ["depth_scale must be a positive number"], 2),
        (dict(depth_scale="-0.001"), ["depth_scale must be a positive number"], 2),
        (dict(crop_center="gt"), ["gt needs ground-truth labels"], 2),
    ]
    for i, (change, words, status) in enumerate(cases):
        out = d / f"out{i}"
        code, _, err = predict(capsys, **{**ok, **change, "out": out})
        assert code == status, (change, err)
        for w in words:
            assert w in err, (change, err)
        if status == 1:
            assert "1 of 1 images failed" in err, (change, err)
        assert not out.exists(), change
    # the real command line: one line of error, no traceback
    p = run_module("src.predict", [f"ckpt={d / 'corrupt.ckpt'}", f"rgb={files['rgb']}", f"depth={files['tiff']}",
                                   f"out={d / 'cli'}"], cwd=d, timeout=120)
    assert p.returncode == 2 and "corrupt.ckpt" in p.stderr and "Traceback" not in p.stderr
    assert not (d / "cli").exists()


def test_depth_centre_finds_synthetic_objects():
    """Within 3 px of the object's footprint centroid on at least 90 % of 20 scenes (measured on 120
    scenes: median 0.5 px, max 1.3 px)."""
    from src.data.centers import depth_center
    from src.data.synthetic import render

    errors = []
    for image_id in range(100, 120):
        sc = render(image_id, 0)
        ys, xs = np.nonzero(sc.mask)
        c = depth_center(sc.depth)
        assert c.method == "depth"
        errors.append(math.hypot(c.x - xs.mean(), c.y - ys.mean()))
    errors = np.array(errors)
    assert (errors <= 3.0).mean() >= 0.9, errors
    assert np.median(errors) < 1.5, errors


def test_centre_kinds_and_fallback():
    from src.data.centers import CenterError, depth_center
    from src.data.view import View

    def crop_center(kind, corners, shape, depth=None, point=None):
        return View().center(shape, corners, depth, point, kind).xy

    flat = np.full((480, 640), 0.7, np.float32) + np.random.default_rng(0).normal(0, 1e-3, (480, 640)).astype(
        np.float32)
    with pytest.warns(UserWarning, match="image centre"):
        c = depth_center(flat)
    assert c.xy == (320.0, 240.0) and c.method == "image (fallback)"
    box = flat.copy()
    box[100:160, 400:500] -= 0.05                      # a 5 cm box standing on the table
    assert crop_center("depth", np.zeros((0, 4, 2)), box.shape, depth=box) == pytest.approx((449.5, 129.5),
                                                                                           abs=0.6)
    assert crop_center("point", np.zeros((0, 4, 2)), (480, 640), point=(10, 20)) == (10.0, 20.0)
    corners = np.array([[[0, 0], [10, 0], [10, 10], [0, 10]]], float)
    assert crop_center("gt", corners, (480, 640)) == (5.0, 5.0)
    assert crop_center("image", corners, (480, 640)) == (320.0, 240.0)
    with pytest.raises(CenterError, match="needs the depth"):
        crop_center("depth", corners, (480, 640))
    with pytest.raises(CenterError, match="outside"):
        crop_center("point", corners, (480, 640), point=(700, 1))
    with pytest.raises(ValueError, match="unknown crop centre"):
        crop_center("nowhere", corners, (480, 640))


def test_k_hypotheses_are_listed_by_confidence(files, tmp_path, capsys):
    ckpt = make_checkpoint(tmp_path / "k.ckpt", K_GRASPS, logits=K_LOGITS)
    cx, cy = 200.0, 150.0
    code, out, err = predict(capsys, ckpt=ckpt, rgb=files["rgb"], depth=files["tiff"], out=tmp_path,
                             crop_center="point", point=f"[{cx},{cy}]")
    assert code == 0, err
    rec = json.loads((tmp_path / "scene_grasp.json").read_text())
    e = np.exp(K_LOGITS)
    order = [1, 0, 2]
    assert [g["score"] for g in rec["grasps"]] == pytest.approx(list((e / e.sum())[order]), abs=1e-6)
    k = CROP / SIZE
    for g, j in zip(rec["grasps"], order):
        x, y, theta, w, h = K_GRASPS[j]
        expect = (cx - CROP / 2 + x * k, cy - CROP / 2 + y * k, theta, w * k, h * k)
        np.testing.assert_allclose([g["x"], g["y"], g["theta_rad"], g["w"], g["h"]], expect, atol=1e-3)
    assert rec["grasp"] == {key: rec["grasps"][0][key] for key in rec["grasp"]}
    assert rec["corners"] == rec["grasps"][0]["corners"] and rec["score"] == rec["grasps"][0]["score"]
    assert "(+2 more)" in out


def test_k_hypotheses_in_the_export(files, tmp_path):
    from src.export import build_export
    from src.inference import load_model

    model = load_model(make_checkpoint(tmp_path / "k.ckpt", K_GRASPS, logits=K_LOGITS))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        exported = torch.jit.script(build_export(model))
    sc = files["scene"]
    with torch.no_grad():
        grasps, scores = exported(torch.from_numpy(sc.rgb), torch.from_numpy(sc.depth.astype(np.float32)),
                                  torch.tensor([200.0, 150.0]))
    e = np.exp(K_LOGITS)
    np.testing.assert_allclose(scores.numpy(), (e / e.sum())[[1, 0, 2]], atol=1e-6)
    k = CROP / SIZE
    expect = [(200 - CROP / 2 + x * k, 150 - CROP / 2 + y * k, t, w * k, h * k)
              for x, y, t, w, h in (K_GRASPS[j] for j in (1, 0, 2))]
    np.testing.assert_allclose(grasps.numpy(), expect, atol=1e-3)


# --------------------------------------------------------------------------
# Folders with bad frames, streaming
# --------------------------------------------------------------------------

def write_pair(folder: Path, stem: str, scene, rgb: bytes | None = None, depth: bool = True) -> None:
    """``<stem>r.png`` (or the bytes ``rgb``) and, with ``depth``, ``<stem>d.tiff``: Cornell naming."""
    if depth:
        cv2.imwrite(str(folder / f"{stem}d.tiff"), scene.depth.astype(np.float32))
    if rgb is None:
        cv2.imwrite(str(folder / f"{stem}r.png"), cv2.cvtColor(scene.rgb, cv2.COLOR_RGB2BGR))
    else:
        (folder / f"{stem}r.png").write_bytes(rgb)


CORRUPT_PNG = b"\x89PNG\r\n\x1a\n not really a png"


def test_folder_goes_on_past_bad_images_through_the_cli(files, tmp_path):
    """Issue #13: one corrupt image and one RGB without its depth; the other two are predicted, both
    errors are named, the last line counts them, the exit status is 1."""
    d, out = tmp_path / "in", tmp_path / "out"
    d.mkdir()
    sc = files["scene"]
    write_pair(d, "pcd0001", sc)
    write_pair(d, "pcd0002", sc, rgb=CORRUPT_PNG)
    write_pair(d, "pcd0003", sc, depth=False)
    write_pair(d, "pcd0004", sc)
    p = run_module("src.predict", [f"ckpt={files['ckpt']}", f"rgb={d}", f"out={out}"], cwd=tmp_path, timeout=120)
    assert p.returncode == 1, p.stderr
    assert sorted(f.name for f in out.glob("*.json")) == ["pcd0001r_grasp.json", "pcd0004r_grasp.json"]
    assert len([line for line in p.stdout.splitlines() if "_grasp.json" in line]) == 2
    errors = p.stderr.strip().splitlines()
    assert any("pcd0002r.png" in e and "cannot be decoded" in e for e in errors), p.stderr
    assert any("pcd0003r.png" in e and "no depth" in e for e in errors), p.stderr
    assert errors[-1] == "error: 2 of 4 images failed" and "Traceback" not in p.stderr


def test_watch_predicts_a_folder_as_it_fills(files, tmp_path, capsys):
    """A thread writes pairs into the watched folder once the watcher has answered the first one: a good
    pair, a corrupt RGB, another good pair and an RGB that never gets its depth. One JSON per good frame,
    with its latency; the bad ones are reported and skipped; the watch ends after its idle timeout."""
    import threading

    d, out = tmp_path / "in", tmp_path / "out"
    d.mkdir()
    sc = files["scene"]
    write_pair(d, "pcd0001", sc)

    def fill():
        first = out / "pcd0001r_grasp.json"
        for _ in range(600):                          # the watcher is running once it has answered
            if first.exists():
                break
            threading.Event().wait(0.05)
        write_pair(d, "pcd0002", sc, rgb=CORRUPT_PNG)
        threading.Event().wait(0.1)
        write_pair(d, "pcd0003", sc)
        write_pair(d, "pcd0004", sc, depth=False)

    writer = threading.Thread(target=fill)
    writer.start()
    code, stdout, err = predict(capsys, ckpt=files["ckpt"], rgb=f"watch:{d}", out=out, idle_timeout=1.5,
                                overlay="false")
    writer.join()
    assert code == 1, err
    assert sorted(f.name for f in out.iterdir()) == ["pcd0001r_grasp.json", "pcd0003r_grasp.json"]
    for name in ("pcd0001r_grasp.json", "pcd0003r_grasp.json"):
        lat = json.loads((out / name).read_text())["latency_ms"]
        assert 0 < lat["forward"] <= lat["total"] <= lat["end_to_end"] and lat["since_arrival"] > 0
    assert "pcd0002r.png" in err and "cannot be decoded" in err
    assert "pcd0004r.png" in err and "still none when the watch ended" in err
    assert "stopped: no new frame for 1.5 s after 4 frames (2 failed)" in err
    assert err.strip().splitlines()[-1] == "error: 2 of 4 frames failed"
    # max_frames stops it at once, on the files already there (in name order)
    code, stdout, err = predict(capsys, ckpt=files["ckpt"], rgb=f"watch:{d}", out=tmp_path / "one", max_frames=1)
    assert code == 0 and "max_frames=1 reached after 1 frames" in err
    assert sorted(f.name for f in (tmp_path / "one").iterdir()) == ["pcd0001r_grasp.json", "pcd0001r_grasp.png"]
    code, _, err = predict(capsys, ckpt=files["ckpt"], rgb=f"watch:{d}", out=d)
    assert code == 2 and "is the watched folder" in err


def test_watch_stops_cleanly_on_ctrl_c(files, tmp_path):
    import signal
    import time

    d, out = tmp_path / "in", tmp_path / "out"
    d.mkdir()
    write_pair(d, "pcd0001", files["scene"])
    p = subprocess.Popen([sys.executable, "-m", "src.predict", f"ckpt={files['ckpt']}", f"rgb=watch:{d}",
                          f"out={out}"], cwd=tmp_path, env=cli_env(), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, preexec_fn=default_signals)
    try:
        deadline = time.monotonic() + 120
        while not (out / "pcd0001r_grasp.json").exists() and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.05)
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=30)
    finally:
        p.kill()
    assert p.returncode == 0, stderr
    assert "stopped: interrupted (Ctrl-C) after 1 frames (0 failed)" in stderr and "Traceback" not in stderr
    assert "pcd0001r_grasp.json" in stdout


def test_video_frames_for_a_checkpoint_without_depth(files, tmp_path, capsys):
    """``rgb=video:PATH`` (what ``video:0`` does with a device, on a file): one JSON per frame; a checkpoint
    that needs depth is refused before the first frame."""
    clip = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"MJPG"), 10, (640, 480))
    assert w.isOpened()
    for _ in range(3):
        w.write(cv2.cvtColor(files["scene"].rgb, cv2.COLOR_RGB2BGR))
    w.release()
    rgb_only = make_checkpoint(tmp_path / "rgb.ckpt", depth="none")
    code, stdout, err = predict(capsys, ckpt=rgb_only, rgb=f"video:{clip}", out=tmp_path / "out")
    assert code == 0, err
    names = sorted(f.name for f in (tmp_path / "out").glob("*.json"))
    assert names == [f"frame_00000{i}_grasp.json" for i in (1, 2, 3)]
    rec = json.loads((tmp_path / "out" / names[0]).read_text())
    assert rec["rgb"] == f"video:{clip}#1" and rec["depth"] is None and "total" in rec["latency_ms"]
    # by hand, as in the first test: the image-centred 300 px crop of a 640 x 480 frame
    k = CROP / SIZE
    assert rec["grasp"]["x"] == pytest.approx(320 - CROP / 2 + VIEW_GRASP[0] * k, abs=1e-3)
    assert "stopped: end of the video file after 3 frames (0 failed)" in err
    code, _, err = predict(capsys, ckpt=files["ckpt"], rgb=f"video:{clip}", out=tmp_path / "no")
    assert code == 2 and "needs depth" in err and "watch:" in err and not (tmp_path / "no").exists()


def test_watch_waits_for_a_writer_that_pauses_mid_file(files, tmp_path, capfd):
    """Issue #21 bug 4: a PNG and a .npy depth each written in two chunks 0.5 s apart. Neither is read
    half-way (no libpng error, no failed frame): the frame is predicted once, from the whole files."""
    import threading

    d, out = tmp_path / "in", tmp_path / "out"
    d.mkdir()
    sc = files["scene"]
    ok, png = cv2.imencode(".png", cv2.cvtColor(sc.rgb, cv2.COLOR_RGB2BGR))
    png = png.tobytes()
    npy_path = tmp_path / "whole.npy"
    np.save(npy_path, sc.depth.astype(np.float32))
    npy = npy_path.read_bytes()

    def write_in_two(path: Path, data: bytes) -> None:
        with open(path, "wb") as fh:
            fh.write(data[: len(data) // 2])
            fh.flush()
            threading.Event().wait(0.5)
            fh.write(data[len(data) // 2:])

    writers = [threading.Thread(target=write_in_two, args=(d / "scene.png", png)),
               threading.Thread(target=write_in_two, args=(d / "scene.npy", npy))]
    for w in writers:
        w.start()
    code, stdout, err = predict(capfd, ckpt=files["ckpt"], rgb=f"watch:{d}", depth=f"watch:{d}", out=out,
                                idle_timeout=1.5, overlay="false")
    for w in writers:
        w.join()
    assert code == 0, err
    assert "libpng" not in err and "error" not in err and "(0 failed)" in err, err
    assert sorted(f.name for f in out.iterdir()) == ["scene_grasp.json"]
    # the same pair written whole, predicted as files
    (tmp_path / "whole.png").write_bytes(png)
    code, _, err = predict(capfd, ckpt=files["ckpt"], rgb=tmp_path / "whole.png", depth=npy_path,
                           out=tmp_path / "ref", overlay="false")
    assert code == 0, err
    ref = json.loads((tmp_path / "ref" / "whole_grasp.json").read_text())["grasp"]
    assert json.loads((out / "scene_grasp.json").read_text())["grasp"] == ref


def test_looks_complete_by_structure(files, tmp_path):
    from src.stream import looks_complete

    ok, png = cv2.imencode(".png", files["scene"].rgb)
    np.save(tmp_path / "a.npy", np.zeros((7, 5), np.float32))
    whole = {"a.png": png.tobytes(), "a.npy": (tmp_path / "a.npy").read_bytes()}
    for name, data in whole.items():
        (tmp_path / name).write_bytes(data)
        assert looks_complete(tmp_path / name), name
        (tmp_path / name).write_bytes(data[:-1])
        assert not looks_complete(tmp_path / name), name
    (tmp_path / "b.tiff").write_bytes(b"II*\x00")                    # no cheap test: the decode decides
    assert looks_complete(tmp_path / "b.tiff")


def test_a_grasp_off_a_tiny_image_is_flagged_and_warned(files, tmp_path, capsys):
    """Issue #21: an 8 x 8 image gave a grasp outside the image without a word. The view grasp (16, 48) of
    the 64-px view of a 300-px crop centred on (4, 4) lies at x = 4 - 150 + 16 * 300 / 64 = -71 px."""
    d = tmp_path / "in"
    d.mkdir()
    cv2.imwrite(str(d / "tiny.png"), np.full((8, 8, 3), 128, np.uint8))
    np.save(d / "tiny.npy", np.full((8, 8), 0.7, np.float32))
    code, _, err = predict(capsys, ckpt=files["ckpt"], rgb=d / "tiny.png", depth=d / "tiny.npy", out=tmp_path / "o",
                           crop_center="image")
    assert code == 0, err
    rec = json.loads((tmp_path / "o" / "tiny_grasp.json").read_text())
    assert rec["grasp"]["x"] == pytest.approx(4 - CROP / 2 + VIEW_GRASP[0] * CROP / SIZE, abs=1e-3)
    assert rec["grasp_inside_image"] is False
    assert (f"warning: {d / 'tiny.png'}: the grasp's centre (-71.0, " in err
            and "lies outside the 8x8 image (the checkpoint's crop is 300 px" in err)
    code, _, err = predict(capsys, ckpt=files["ckpt"], rgb=files["rgb"], depth=files["tiff"], out=tmp_path / "p")
    assert code == 0 and "warning" not in err
    assert json.loads(next((tmp_path / "p").glob("*.json")).read_text())["grasp_inside_image"] is True
