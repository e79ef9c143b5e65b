"""src.predict and src.data.centers: original-pixel outputs, pairing, label-free centres, bad inputs."""

from __future__ import annotations

import json
import math
import warnings

import cv2
import numpy as np
import pytest
import torch

from helpers import CROP, K_GRASPS, K_LOGITS, SIZE, VIEW_GRASP, make_checkpoint, predict, run_module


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
    scenes of generator version 5: median 0.7 px, max 2.6 px)."""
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
