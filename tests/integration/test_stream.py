"""src.predict over folders and streams: bad frames skipped and reported, watch mode (files as they are
written, writers that pause mid-file, Ctrl-C), video frames for a checkpoint without depth."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from helpers import CROP, SIZE, VIEW_GRASP, cli_env, default_signals, make_checkpoint, predict, run_module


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
