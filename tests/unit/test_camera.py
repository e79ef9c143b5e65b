"""src.camera and src.predict's camera-frame grasps: intrinsics files, Euclidean vs z depth, grasps in metres
against hand-computed numbers and against the synthetic generator's own geometry."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from src.camera import (Camera, CameraError, DepthError, camera_from_setting, camera_grasp, load_camera,
                        rectangle_pixels)

# the synthetic generator's camera, written down by hand (src/data/synthetic/camera.py)
F, CX, CY = 525.0, 320.0, 240.0
SYNTH = Camera(F, F, CX, CY, 640, 480)


# --------------------------------------------------------------------------
# Intrinsics
# --------------------------------------------------------------------------

def test_camera_files_ros_fields_and_errors(tmp_path):
    # `rostopic echo -n1 /camera/color/camera_info` output: a header, D, K as 9 numbers, a '---' document end
    (tmp_path / "info.yaml").write_text(
        "header:\n  frame_id: camera_color_optical_frame\nheight: 480\nwidth: 640\ndistortion_model: plumb_bob\n"
        "D: [0.0, 0.0, 0.0, 0.0, 0.0]\nK: [615.5, 0.0, 322.25, 0.0, 616.0, 241.5, 0.0, 0.0, 1.0]\n---\n")
    (tmp_path / "k33.json").write_text(json.dumps({"K": [[600, 0, 310], [0, 601, 250], [0, 0, 1]],
                                                   "width": 640, "height": 480}))
    # camera_calibration's file (ROS 1 and 2)
    (tmp_path / "calib.yaml").write_text("image_width: 1280\nimage_height: 720\ncamera_matrix:\n  rows: 3\n"
                                         "  cols: 3\n  data: [900, 0, 640, 0, 905, 360, 0, 0, 1]\n")
    c = load_camera(tmp_path / "info.yaml")
    assert (c.fx, c.fy, c.cx, c.cy, c.width, c.height) == (615.5, 616.0, 322.25, 241.5, 640, 480)
    c = camera_from_setting(str(tmp_path / "k33.json"))
    assert (c.fx, c.fy, c.cx, c.cy) == (600, 601, 310, 250)
    c = load_camera(tmp_path / "calib.yaml")
    assert (c.fx, c.fy, c.cx, c.cy, c.width, c.height) == (900, 905, 640, 360, 1280, 720)
    with pytest.raises(Exception, match="1280x720"):
        c.check_size(640, 480, "image a.png")
    c.check_size(1280, 720, "image a.png")
    c = camera_from_setting({"file": None, "fx": 500, "fy": 510, "cx": 300, "cy": 200, "width": None,
                             "height": None})
    assert (c.fx, c.fy, c.cx, c.cy, c.width) == (500, 510, 300, 200, None)
    assert camera_from_setting({"file": None, "fx": None, "fy": None, "cx": None, "cy": None}) is None
    (tmp_path / "bad.yaml").write_text("K: [1, 2, 3, 4, 5, 6, 7, 8, 9]\n")
    (tmp_path / "none.yaml").write_text("width: 640\n")
    for setting, words in ((str(tmp_path / "bad.yaml"), "not a pinhole"),
                           (str(tmp_path / "none.yaml"), "no intrinsics"),
                           (str(tmp_path / "missing.yaml"), "does not exist"),
                           ({"fx": 500, "fy": None, "cx": 1, "cy": 2}, "missing camera.fy"),
                           ({"file": str(tmp_path / "info.yaml"), "fx": 5}, "not both")):
        with pytest.raises(CameraError, match=words):
            camera_from_setting(setting)
    # issue #21: a negative height and fx = 1e308 used to pass
    (tmp_path / "tall.yaml").write_text("K: [500, 0, 320, 0, 500, 240, 0, 0, 1]\nwidth: 640\nheight: -480\n")
    (tmp_path / "far.yaml").write_text("K: [1e308, 0, 320, 0, 500, 240, 0, 0, 1]\n")
    for setting, words in ((str(tmp_path / "tall.yaml"), "camera height must be a whole number of pixels"),
                           (str(tmp_path / "far.yaml"), "beyond 1e\\+08 pixels")):
        with pytest.raises(CameraError, match=words):
            camera_from_setting(setting)


# --------------------------------------------------------------------------
# Hand-computed geometry
# --------------------------------------------------------------------------

def test_euclidean_depth_of_a_plane_becomes_its_z():
    # a plane 0.8 m in front of the camera: at the top-left pixel the ray is
    # sqrt(1 + (320/525)^2 + (240/525)^2) = sqrt(1.58050) = 1.25718 times longer than z
    assert float(SYNTH.ray(0, 0)) == pytest.approx(1.25718, abs=1e-5)
    assert float(SYNTH.z_of(0.8 * 1.25718, 0, 0, "euclidean")) == pytest.approx(0.8, abs=1e-5)
    assert float(SYNTH.z_of(0.8, 0, 0, "z")) == 0.8
    assert float(SYNTH.z_of(0.8, CX, CY, "euclidean")) == 0.8          # on the optical axis they agree


def test_rectangle_pixels_counted_by_hand():
    # axis-aligned, centre (10, 10), opening 8, jaw 4: |du| <= 4 and |dv| <= 2 -> 9 x 5 pixels; the central
    # half: |du| <= 2, |dv| <= 1 -> 5 x 3; turned by 90 degrees the opening runs down the rows
    assert len(rectangle_pixels((10, 10, 0, 8, 4), (40, 40))[0]) == 45
    u, v = rectangle_pixels((10, 10, 0, 8, 4), (40, 40), 0.5)
    assert len(u) == 15 and (u.min(), u.max(), v.min(), v.max()) == (8, 12, 9, 11)
    u, v = rectangle_pixels((10, 10, -math.pi / 2, 8, 4), (40, 40), 0.5)
    assert (u.min(), u.max(), v.min(), v.max()) == (9, 11, 8, 12)
    assert len(rectangle_pixels((10, 10, 0, 0.1, 0.1), (40, 40), 0.5)[0]) == 1   # at least the centre pixel
    assert len(rectangle_pixels((100, 100, 0, 8, 4), (40, 40))[0]) == 0


def test_grasp_in_metres_by_hand():
    cam = Camera(500.0, 250.0, 320.0, 240.0)
    depth = np.full((480, 640), 1.0)
    valid = np.ones_like(depth, bool)
    # 100 px right of the principal point at z = 1 m: x = 100 / 500 = 0.2 m; opening 50 px along x
    # -> 50 / fx = 0.1 m; jaw 20 px along y -> 20 / fy = 0.08 m
    g = camera_grasp((420, 240, 0.0, 50, 20), depth, valid, cam, "z")
    np.testing.assert_allclose(g["position_m"], [0.2, 0.0, 1.0], atol=1e-12)
    assert g["width_m"] == pytest.approx(0.1) and g["jaw_m"] == pytest.approx(0.08)
    assert g["approach"] == [0, 0, 1] and g["depth"]["statistic"] == "median"
    # 30 degrees (clockwise on screen = about +z): quaternion (0, 0, sin 15, cos 15), opening (cos 30, sin 30, 0)
    g = camera_grasp((320, 290, math.radians(30), 40, 10), depth * 2, valid, cam, "z")
    np.testing.assert_allclose(g["position_m"], [0.0, 50 * 2 / 250, 2.0], atol=1e-12)
    np.testing.assert_allclose(g["quaternion_xyzw"], [0, 0, math.sin(math.radians(15)), math.cos(math.radians(15))])
    np.testing.assert_allclose(np.array(g["rotation_matrix"]) @ [1, 0, 0], [math.sqrt(3) / 2, 0.5, 0], atol=1e-12)
    # opening along 30 degrees, 40 px at z = 2: 2 * 40 * sqrt((cos30/500)^2 + (sin30/250)^2) = 0.21166 m
    assert g["width_m"] == pytest.approx(0.211660, abs=1e-6)
    assert g["rotation_z_deg"] == pytest.approx(30.0)


def test_depth_statistic_skips_holes_and_outliers():
    cam = Camera(500.0, 500.0, 320.0, 240.0)
    depth = np.full((480, 640), 0.9)
    valid = np.ones_like(depth, bool)
    grasp = (100, 100, 0.0, 40, 20)                   # central part: |du| <= 10, |dv| <= 5 -> 21 x 11 = 231 px
    depth[95:106, 90:111] = 0.7                       # the object's top under the middle
    depth[95:98, 90:111] = 0.3                        # a 3-row streak of outliers: 63 px, fewer than half
    valid[100:103, 90:111] = False                    # and 3 rows of holes
    g = camera_grasp(grasp, depth, valid, cam, "z")
    assert g["position_m"][2] == pytest.approx(0.7)
    assert g["depth"]["holes_skipped"] == 63 and g["depth"]["pixels"] == 231 - 63 and g["depth"]["region"] == "central"
    valid[95:106, 90:111] = False                     # no valid depth in the middle: the whole rectangle
    g = camera_grasp(grasp, depth, valid, cam, "z")
    assert g["depth"]["region"] == "whole rectangle" and g["position_m"][2] == pytest.approx(0.9)
    valid[:] = False
    with pytest.raises(DepthError):
        camera_grasp(grasp, depth, valid, cam, "z")


# --------------------------------------------------------------------------
# Against the synthetic generator's truth
# --------------------------------------------------------------------------

def generator_truth(scene, grasp) -> tuple[np.ndarray, float, float, float]:
    """From the generator's geometry alone (the table plane and its tilt, the object's pose and heights):
    the grasp centre in metres; the opening as the generator sizes it (object sizes are pixels at
    REF_DEPTH); the opening back-projected from the rectangle's two ends at the true depth through the
    pinhole; and how far apart those two are. The generator draws an object's footprint at the table's
    scale, so its top, ``height`` nearer, looks ``w height / z`` smaller than a pinhole camera shows it."""
    from src.data.synthetic import REF_DEPTH
    from src.grasp import grasps_to_corners, invert, transform_points

    p = scene.plan
    x, y, _, w, _ = grasp
    (tx, ty), d0 = p.tilt, p.table_depth
    z_table = d0 + tx * (x - CX) / CX + ty * (y - CY) / CY             # render()'s table plane
    ox, oy = transform_points(np.array([x, y]), invert(p.matrix))
    height = max([float(pr.heights(ox, oy)) for pr in p.geometry.prims if pr.sdf(ox, oy) <= 0] or [0.0])
    z = z_table - height
    c = grasps_to_corners(np.asarray(grasp))
    ends = [(c[0] + c[3]) / 2, (c[1] + c[2]) / 2]                      # the middles of the two jaw edges
    a, b = (np.array([(u - CX) * z / F, (v - CY) * z / F, z]) for u, v in ends)
    nominal = w / p.scale * REF_DEPTH / F
    return np.array([(x - CX) * z / F, (y - CY) * z / F, z]), nominal, float(np.linalg.norm(b - a)), \
        nominal * height / z_table


@pytest.mark.slow      # over 0.8 s alone (docs/tests.md)
def test_synthetic_scenes_centre_and_width_within_5_mm():
    """Every positive rectangle of 16 scenes, placed in the camera frame from the depth the generator
    wrote (noisy, quantised, with holes): the centre within 5 mm of the generator's truth (measured: at
    most 2.9 mm over 69 rectangles; 11 mm without the Euclidean-to-z conversion), the opening within 5 mm
    of the rectangle back-projected at the true depth (0.4 mm), and within 5 mm of the generator's own
    size where its footprint drawing is within 2.5 mm of a pinhole camera's (10 rectangles, 2.4 mm)."""
    from src.data.synthetic import render
    from src.grasp import corners_to_grasps

    centre_err, width_err, nominal_err, as_z_err = [], [], [], []
    for image_id in range(100, 132, 2):
        sc = render(image_id, 0)
        for g in corners_to_grasps(sc.plan.pos):
            truth, nominal, width, drawing = generator_truth(sc, g)
            got = camera_grasp(g, sc.depth_raw, ~sc.holes, SYNTH, "euclidean")
            centre_err.append(np.linalg.norm(np.array(got["position_m"]) - truth))
            width_err.append(abs(got["width_m"] - width))
            if drawing < 0.0025:
                nominal_err.append(abs(got["width_m"] - nominal))
            # the same depth read as z (no conversion): what the conversion is for
            as_z_err.append(np.linalg.norm(np.array(camera_grasp(g, sc.depth_raw, ~sc.holes, SYNTH, "z")
                                                    ["position_m"]) - truth))
            # a z-depth image (ROS-like, holes as 0) gives the same grasp
            zgot = camera_grasp(g, sc.z, sc.z > 0, SYNTH, "z")
            assert np.linalg.norm(np.array(zgot["position_m"]) - truth) < 0.005
    assert len(centre_err) > 60 and len(nominal_err) >= 8
    assert max(centre_err) < 0.005, max(centre_err)
    assert max(width_err) < 0.005, max(width_err)
    assert max(nominal_err) < 0.005, max(nominal_err)
    assert max(as_z_err) > 0.005                      # without the conversion some are off by more


@pytest.mark.slow      # over 0.8 s alone (docs/tests.md)
def test_predict_writes_the_metric_grasp(tmp_path, capsys):
    """``python -m src.predict ... camera=cam.yaml``: a checkpoint that outputs the scene's own positive
    rectangles gives them back in metres, within 5 mm of the generator's truth, from a Euclidean float
    tiff and from a ROS-style z-depth 16-bit PNG in mm."""
    from helpers import CROP, SIZE, make_checkpoint, predict

    from src.data.synthetic import render
    from src.grasp import corners_to_grasps

    sc = render(129, 0)                                # a flat L-shape, 2.9 cm tall
    grasps = corners_to_grasps(sc.plan.pos)
    px, py = (round(v) for v in sc.plan.centre)
    k = SIZE / CROP
    view = [((x - px + CROP / 2) * k, (y - py + CROP / 2) * k, t, w * k, h * k) for x, y, t, w, h in grasps]
    ckpt = make_checkpoint(tmp_path / "scene.ckpt", view, logits=list(range(len(view), 0, -1)))
    cv2.imwrite(str(tmp_path / "rgb.png"), cv2.cvtColor(sc.rgb, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(tmp_path / "euclid.tiff"), sc.depth_raw)                            # holes are 0
    cv2.imwrite(str(tmp_path / "z_mm.png"), np.round(sc.z * 1000).astype(np.uint16))
    (tmp_path / "cam.yaml").write_text("width: 640\nheight: 480\nK: [525.0, 0.0, 320.0, 0.0, 525.0, 240.0, 0.0, "
                                       "0.0, 1.0]\nD: [0, 0, 0, 0, 0]\n")
    for depth, kind in (("euclid.tiff", "euclidean"), ("z_mm.png", "z")):
        out = tmp_path / kind
        code, stdout, err = predict(capsys, ckpt=ckpt, rgb=tmp_path / "rgb.png", depth=tmp_path / depth, out=out,
                                    crop_center="point", point=f"[{px},{py}]", camera=tmp_path / "cam.yaml",
                                    depth_kind=kind)
        assert code == 0, err
        rec = json.loads((out / "rgb_grasp.json").read_text())
        assert "x right, y down, z forward" in rec["camera"]["frame"] and rec["camera"]["depth_kind"] == kind
        assert "median" in rec["camera"]["depth_statistic"] and rec["camera"]["fx"] == F
        assert len(rec["grasps"]) == len(grasps) and rec["camera_frame"] == rec["grasps"][0]["camera_frame"]
        for r, g in zip(rec["grasps"], grasps):
            np.testing.assert_allclose([r["x"], r["y"], r["w"]], g[[0, 1, 3]], atol=1e-3)
            truth, nominal, width, _ = generator_truth(sc, g)
            m = r["camera_frame"]
            assert np.linalg.norm(np.array(m["position_m"]) - truth) < 0.005, (m["position_m"], truth)
            assert abs(m["width_m"] - width) < 0.005 and abs(m["width_m"] - nominal) < 0.005
            assert m["approach"] == [0, 0, 1] and m["rotation_z_rad"] == pytest.approx(r["theta_rad"])
            assert m["depth"]["statistic"] == "median" and m["depth"]["pixels"] > 0
        assert "camera (" in stdout
    # the same intrinsics as camera.fx/fy/cx/cy on the command line
    code, _, err = predict(capsys, ckpt=ckpt, rgb=tmp_path / "rgb.png", depth=tmp_path / "euclid.tiff",
                           out=tmp_path / "fx", crop_center="point", point=f"[{px},{py}]", depth_kind="euclidean",
                           **{"camera.fx": F, "camera.fy": F, "camera.cx": CX, "camera.cy": CY})
    assert code == 0, err
    by_file = json.loads((tmp_path / "euclidean" / "rgb_grasp.json").read_text())["camera_frame"]
    assert json.loads((tmp_path / "fx" / "rgb_grasp.json").read_text())["camera_frame"] == by_file
    # a camera for another image size is refused for that image, saying both sizes
    (tmp_path / "hd.yaml").write_text("width: 1280\nheight: 720\nK: [900, 0, 640, 0, 900, 360, 0, 0, 1]\n")
    code, _, err = predict(capsys, ckpt=ckpt, rgb=tmp_path / "rgb.png", depth=tmp_path / "euclid.tiff",
                           out=tmp_path / "hd", camera=tmp_path / "hd.yaml", depth_kind="euclidean")
    assert code == 1 and "640x480" in err and "1280x720" in err and not (tmp_path / "hd").exists()
