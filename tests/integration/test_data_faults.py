"""Faults of the data (issues #13, #21): a feature-cache build killed with ``kill -9``, and the data summary's
counts of dropped rectangles, samples without positives, labels far outside the image and depth holes."""

from __future__ import annotations

import json
import logging
import multiprocessing as mp
import os
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import cv2
import numpy as np

from src.data import cache as C

from helpers import variant_set


SPEC = {"backbone": {"name": "x", "weights": "abc"}, "crop_size": 300}



SHAPE = (500, 1, 1000)          # 500 images x 1 variant x 1000 float16 features: 1 MB



def _get(root: Path, build):
    n, v, f = SHAPE
    return C.get_or_build(root, SPEC, n, f, [(0.0, 1.0)] * v, [str(i) for i in range(n)], build)



def _build_then_hang(root):
    def build(out):
        out[...] = 1.0
        out.flush()
        time.sleep(600)
    _get(Path(root), build)



def _disk_bytes(folder: Path) -> int:
    return sum(f.stat().st_blocks * 512 for f in folder.rglob("*"))



def _fill(out):
    out[...] = 2.0



def test_a_killed_cache_build_is_removed_by_the_next_build(tmp_path, caplog):
    root = tmp_path / "cache"
    proc = mp.get_context("fork").Process(target=_build_then_hang, args=(root,))
    proc.start()
    deadline = time.time() + 60
    while not list(root.glob(".*.building/features.npy")) and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)                                  # the features are written; it sleeps
    os.kill(proc.pid, signal.SIGKILL)
    proc.join(10)
    (stale,) = root.glob(".*.building")
    size = _disk_bytes(stale)
    assert size >= 1_000_000
    with caplog.at_level(logging.INFO, logger="src.data.cache"):
        cache = _get(root, _fill)
    assert np.all(cache.features == 2.0)
    assert not list(root.glob(".*.building"))
    msg = [r.getMessage() for r in caplog.records if "stale build" in r.getMessage()]
    assert len(msg) == 1 and str(stale) in msg[0] and f"pid {proc.pid}" in msg[0]
    assert f"freeing {size / 1e6:.1f} MB" in msg[0]



def test_only_builds_whose_owner_is_gone_are_removed(tmp_path, caplog):
    root = tmp_path / "cache"
    key = _get(root, _fill).path.name
    shutil.rmtree(root / key)                        # so that the next call builds (and cleans up) again
    dead = subprocess.Popen(["true"])
    dead.wait()
    alive = subprocess.Popen(["sleep", "60"])
    here = socket.gethostname()
    owners = {
        "dead": {"pid": dead.pid, "host": here, "started": None},
        "reused_pid": {"pid": alive.pid, "host": here, "started": -1},      # the pid now runs something else
        "no_owner": None,
        "alive": {"pid": alive.pid, "host": here, "started": C._start_time(alive.pid)},
        "other_host": {"pid": dead.pid, "host": here + "-elsewhere", "started": None},
    }
    for name, owner in owners.items():
        d = root / f".{key}.{name}.building"
        d.mkdir()
        (d / "features.npy").write_bytes(b"\1" * 10_000)
        if owner is not None:
            (d / C.OWNER_FILE).write_text(json.dumps(owner))
    try:
        with caplog.at_level(logging.INFO, logger="src.data.cache"):
            _get(root, _fill)
    finally:
        alive.kill()
    left = sorted(p.name.split(".")[2] for p in root.glob(".*.building"))
    assert left == ["alive", "other_host"]
    removed = [r.getMessage() for r in caplog.records if "stale build" in r.getMessage()]
    assert len(removed) == 3 and all("MB" in m for m in removed)
    assert any("keeping" in r.getMessage() and "alive" in r.getMessage() for r in caplog.records)
    assert not (root / key / C.OWNER_FILE).exists()    # a finished cache holds its features and index only



NAN_RECT = "NaN NaN\n" * 4



def test_data_summaries_count_every_dropped_rectangle_and_name_the_empty_samples(synth_root, tmp_path, caplog):
    from src.data import cornell
    from src.data.datamodule import GraspDataModule

    samples = sorted(cornell.discover(synth_root), key=lambda s: s.pos.name)
    rel = {s: s.pos.relative_to(synth_root).as_posix() for s in samples}
    write = {rel[samples[1]]: (NAN_RECT * 3).encode(),                              # all NaN: excluded, 3 dropped
             rel[samples[2]]: (samples[2].pos.read_text().rstrip("\n") + "\n" + NAN_RECT).encode()}  # 1 dropped
    write.update({rel[s]: b"" for s in samples[20:31]})                              # 11 more without positives
    root = variant_set(synth_root, tmp_path / "set", write=write)
    dm = GraspDataModule(root=str(root), batch_size=8, batches_per_epoch=2, seed=0, view={"input_size": 64, "crop_size": 300})
    with caplog.at_level(logging.INFO, logger="src.data.datamodule"):
        dm.setup("fit")
    empty = [samples[1]] + samples[20:31]
    names = [s.pos.name.replace("cpos.txt", "") for s in empty]
    text = caplog.text
    assert f"12 of {len(samples)} samples have no positive rectangle and are excluded: " \
           f"{', '.join(names[:10])} and 2 more" in text
    assert names[10] not in text
    # 3 + 1: the excluded sample's rectangles are counted too
    assert f"4 rectangle(s) with NaN coordinates were dropped, in 2 sample(s): {names[0]} (3), " in text
    assert sum(len(s) for s in dm.stores.values()) == len(samples) - 12



def test_labels_centred_far_outside_the_image_are_dropped_and_counted(synth_root, tmp_path, caplog):
    """Issue #21: a typo'd coordinate (1e30, 4e9) is not a grasp; with crop_center=gt it would put the crop at
    8e28. A rectangle centred beyond half the image's size outside it is dropped, per file and in the
    summary; one just past the edge (an object cut by the frame) is kept."""
    from src.data import cornell
    from src.data.datamodule import GraspDataModule

    assert cornell.png_size(sorted(cornell.discover(synth_root), key=lambda s: s.pos.name)[0].rgb) == (640, 480)
    assert cornell.png_size(tmp_path) is None
    near_edge = "630 100\n660 100\n660 110\n630 110\n"          # centre (645, 105): 5 px past the right edge
    far = "1e30 0\n1e30 10\n1.00001e30 10\n1.00001e30 0\n" + "4e9 5\n4e9 15\n4.0001e9 15\n4.0001e9 5\n"
    label = tmp_path / "pcd0100cpos.txt"
    label.write_text(near_edge + far + "100 100\n140 100\n140 120\n100 120\n")
    r = cornell.read_rectangles(label, (640, 480))
    assert (len(r.corners), r.dropped_outside, r.dropped_nan, r.dropped_degenerate) == (2, 2, 0, 0)
    assert len(cornell.read_rectangles(label).corners) == 4          # no image size given: no range check

    samples = sorted(cornell.discover(synth_root), key=lambda s: s.pos.name)
    rel = samples[3].pos.relative_to(synth_root).as_posix()
    root = variant_set(synth_root, tmp_path / "set",
                       write={rel: (samples[3].pos.read_text().rstrip("\n") + "\n" + far).encode()})
    dm = GraspDataModule(root=str(root), batch_size=8, batches_per_epoch=2, seed=0, view={"input_size": 64, "crop_size": 300, "crop_center": "gt"})
    with caplog.at_level(logging.INFO, logger="src.data.datamodule"):
        dm.setup("fit")
    name = samples[3].pos.name.replace("cpos.txt", "")
    assert f"2 rectangle(s) centred outside the image were dropped, in 1 sample(s): {name} (2)" in caplog.text
    centres = np.concatenate([np.asarray(s.centers) for s in dm.stores.values()])
    assert np.abs(centres).max() < 1000                                # no crop centred at 8e28
    from src.data.prepare import prepare

    report = prepare(root, progress=False)
    assert report.other_dropped == 2 and report.other_files == [str(root / rel)]
    assert f"degenerate or off-image rectangles dropped: 2 (in 1 file: {root / rel})" in report.summary()



def test_depth_holes_are_counted_in_the_data_summary(synth_root, tmp_path, caplog):
    """Issue #21 item 1: out-of-range and non-finite depth pixels are holes, filled and counted."""
    from src.data import cornell
    from src.data.datamodule import GraspDataModule

    samples = sorted(cornell.discover(synth_root), key=lambda s: s.pos.name)
    s = samples[5]
    depth = cornell.read_depth_tiff(s.depth_tiff)
    depth[240, 320], depth[0, 0], depth[1, 1] = 7e4, np.nan, -1.0     # too far, not finite, not positive
    ok, buf = cv2.imencode(".tiff", depth)
    rel = s.depth_tiff.relative_to(synth_root).as_posix()
    root = variant_set(synth_root, tmp_path / "set", write={rel: buf.tobytes()})
    before = int(cornell.depth_holes(cornell.read_depth_tiff(s.depth_tiff)).sum())
    dm = GraspDataModule(root=str(root), batch_size=8, batches_per_epoch=2, seed=0, view={"input_size": 64, "crop_size": 300})
    with caplog.at_level(logging.INFO, logger="src.data.datamodule"):
        dm.setup("fit")
    name = s.pos.name.replace("cpos.txt", "")
    assert f"{name} ({before + 3})" in caplog.text and "hole pixel(s) filled" in caplog.text
    for store in dm.stores.values():
        for i in range(len(store)):
            assert np.isfinite(np.asarray(store.depth[i], dtype=np.float32)).all()
