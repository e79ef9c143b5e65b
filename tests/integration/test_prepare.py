"""``python -m src.data.prepare`` on a tiny hand-built data set."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from src.data import cornell
from src.data.cornell import CornellSample, read_depth_tiff, read_pcd_depth, write_depth_tiff, write_pcd
from src.data.prepare import Failure, PrepareReport, main, prepare

H, W = cornell.IMAGE_SHAPE
RECT = "10 20\n30 20\n30 40\n10 40\n"
NAN_RECT = "NaN NaN\nNaN NaN\nNaN NaN\nNaN NaN\n"


def _cloud(path, seed):
    """A small cloud: 40 points at 0.6 .. 1.0 m on random pixels."""
    rng = np.random.default_rng(seed)
    index = rng.choice(H * W, 40, replace=False)
    xyz = np.column_stack([rng.uniform(-50, 50, (40, 2)), rng.uniform(600, 1000, 40)])
    write_pcd(path, xyz, rng.uniform(0, 1.6e7, 40), index)


def _rgb(path, size=(W, H)):
    img = np.zeros((size[1], size[0], 3), np.uint8)
    img[::7, ::5] = (30, 90, 200)
    assert cv2.imwrite(str(path), img)


def build(root, corrupt_png=True):
    """Three samples.

    * ``01/pcd0100``: clean, two positives and one negative;
    * ``01/pcd0101``: its positive file holds one rectangle and two NaN ones;
    * ``02/pcd0200``: an empty positive file, a NaN negative and (``corrupt_png``) a corrupt png.
    """
    layout = {
        100: ("01", RECT + RECT, RECT),
        101: ("01", NAN_RECT + RECT + "\n" + NAN_RECT, RECT),
        200: ("02", "", RECT + NAN_RECT),
    }
    samples = {}
    for seed, (sid, (folder, pos, neg)) in enumerate(layout.items()):
        s = CornellSample(sid, root / folder)
        s.folder.mkdir(parents=True, exist_ok=True)
        s.pos.write_text(pos)
        s.neg.write_text(neg)
        _cloud(s.cloud, seed)
        _rgb(s.rgb)
        samples[sid] = s
    if corrupt_png:
        samples[200].rgb.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0truncated" * 20)
    return samples


def all_files(root):
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())


@pytest.fixture
def data(tmp_path):
    root = tmp_path / "cornell"
    return root, build(root)


def test_writes_tiffs_equal_to_the_point_cloud_depth(data):
    root, samples = data
    before = all_files(root)
    report = prepare(root, progress=False)
    for s in samples.values():
        tiff = read_depth_tiff(s.depth_tiff)
        assert tiff.dtype == np.float32 and tiff.shape == (H, W)
        np.testing.assert_array_equal(tiff, read_pcd_depth(s.cloud))
    # exactly the three tiffs were added: no temporary file anywhere
    assert all_files(root) == sorted(before + ["01/pcd0100d.tiff", "01/pcd0101d.tiff", "02/pcd0200d.tiff"])
    assert report.tiffs_written == 3 and report.tiffs_present == 0


def test_summary_counts(data):
    root, samples = data
    report = prepare(root, progress=False)
    assert report.samples == 3
    assert report.tiffs_written == 3 and report.tiffs_present == 0
    assert report.nan_dropped == 3
    assert report.nan_files == [str(samples[101].pos), str(samples[200].neg)]
    assert report.no_positives == [200]
    assert len(report.failures) == 1
    failure = report.failures[0]
    assert failure.path == str(samples[200].rgb)
    assert "cannot be decoded" in failure.message and str(samples[200].rgb) in failure.message
    assert not report.ok and report.exit_code == 1

    text = report.summary()
    assert "samples found:               3" in text
    assert "depth tiffs written:         3" in text
    assert "depth tiffs already present: 0" in text
    assert "NaN rectangles dropped:      3 (in 2 files)" in text
    assert "samples without positives:   1: pcd0200" in text
    assert "files that failed:           1" in text
    assert f"\n    RGB image {samples[200].rgb} cannot be decoded" in text


def test_rerun_keeps_existing_tiffs(data):
    root, samples = data
    prepare(root, progress=False)
    stamps = {}
    for s in samples.values():
        os.utime(s.depth_tiff, (1_000_000_000, 1_000_000_000))
        stamps[s.id] = (s.depth_tiff.read_bytes(), s.depth_tiff.stat().st_mtime_ns)
    report = prepare(root, progress=False)
    assert report.tiffs_written == 0 and report.tiffs_present == 3
    for s in samples.values():
        assert (s.depth_tiff.read_bytes(), s.depth_tiff.stat().st_mtime_ns) == stamps[s.id]


def test_existing_tiff_not_overwritten_unless_asked(data):
    root, samples = data
    s = samples[100]
    write_depth_tiff(s.depth_tiff, np.full((H, W), 0.25, np.float32))
    os.utime(s.depth_tiff, (1_000_000_000, 1_000_000_000))
    sentinel, mtime = s.depth_tiff.read_bytes(), s.depth_tiff.stat().st_mtime_ns

    report = prepare(root, progress=False)
    assert report.tiffs_written == 2 and report.tiffs_present == 1
    assert s.depth_tiff.read_bytes() == sentinel and s.depth_tiff.stat().st_mtime_ns == mtime

    assert main([str(root), "--workers", "1", "--no-progress"]) == 1   # the corrupt png
    assert s.depth_tiff.read_bytes() == sentinel and s.depth_tiff.stat().st_mtime_ns == mtime

    assert main([str(root), "--overwrite", "--workers", "1", "--no-progress"]) == 1
    np.testing.assert_array_equal(read_depth_tiff(s.depth_tiff), read_pcd_depth(s.cloud))
    assert s.depth_tiff.read_bytes() != sentinel
    report = prepare(root, overwrite=True, progress=False)
    assert report.tiffs_written == 3 and report.tiffs_present == 0
    assert not [f for f in all_files(root) if f.endswith(".tmp") or "/." in f]


def test_process_pool_gives_the_same_report(data, tmp_path):
    root, _ = data
    other = tmp_path / "other"
    build(other)
    serial = prepare(other, workers=1, progress=False)
    pooled = prepare(root, workers=2, progress=False)
    assert pooled.samples == serial.samples == 3
    assert (pooled.tiffs_written, pooled.tiffs_present, pooled.nan_dropped) == (3, 0, 3)
    assert pooled.no_positives == serial.no_positives == [200]
    assert [f.path.replace(str(root), "") for f in pooled.failures] == \
           [f.path.replace(str(other), "") for f in serial.failures]
    assert [f.replace(str(root), "") for f in pooled.nan_files] == \
           [f.replace(str(other), "") for f in serial.nan_files]
    for rel in ("01/pcd0100d.tiff", "01/pcd0101d.tiff", "02/pcd0200d.tiff"):
        assert (root / rel).read_bytes() == (other / rel).read_bytes()


def test_bad_files_are_reported_and_the_rest_processed(tmp_path):
    root = tmp_path / "cornell"
    samples = build(root, corrupt_png=False)
    samples[100].cloud.write_text("VERSION .7\nFIELDS x y z rgb index\nDATA binary\n\x00\x01")
    samples[101].neg.unlink()
    samples[101].pos.write_text(RECT + "1 2\n")                      # an incomplete rectangle
    samples[200].depth_tiff.write_bytes(b"II*\x00 definitely not a tiff")
    report = prepare(root, progress=False)
    lines = {f.path: f.line() for f in report.failures}
    assert set(lines) == {str(samples[100].cloud), str(samples[101].neg), str(samples[101].pos),
                          str(samples[200].depth_tiff)}
    assert "DATA ascii" in lines[str(samples[100].cloud)]
    assert f"{samples[101].pos}:5" in lines[str(samples[101].pos)]
    assert "--overwrite" in lines[str(samples[200].depth_tiff)]
    assert all("\n" not in line for line in lines.values())
    assert not samples[100].depth_tiff.exists()                   # nothing written for a bad cloud
    assert samples[101].depth_tiff.is_file()                      # the others were still processed
    assert samples[200].depth_tiff.read_bytes() == b"II*\x00 definitely not a tiff"   # kept
    assert report.tiffs_written == 1 and report.tiffs_present == 0
    assert report.no_positives == [200]      # 101 is not listed: its positive file could not be read
    assert report.exit_code == 1

    # --overwrite rebuilds the bad tiff from its cloud
    report = prepare(root, overwrite=True, progress=False)
    assert str(samples[200].depth_tiff) not in {f.path for f in report.failures}
    np.testing.assert_array_equal(read_depth_tiff(samples[200].depth_tiff),
                                  read_pcd_depth(samples[200].cloud))
    assert not [f for f in all_files(root) if f.endswith(".tmp") or "/." in f]


def test_overwrite_without_cloud_keeps_the_tiff(tmp_path):
    root = tmp_path / "cornell"
    s = build(root, corrupt_png=False)[100]
    write_depth_tiff(s.depth_tiff, np.full((H, W), 0.25, np.float32))
    s.cloud.unlink()
    sentinel = s.depth_tiff.read_bytes()
    report = prepare(root, progress=False)
    assert report.ok and report.tiffs_present == 1 and report.tiffs_written == 2
    report = prepare(root, overwrite=True, progress=False)
    assert [f.path for f in report.failures] == [str(s.cloud)]
    assert s.depth_tiff.read_bytes() == sentinel


def test_rgb_of_the_wrong_size_fails(tmp_path):
    root = tmp_path / "cornell"
    s = build(root, corrupt_png=False)[101]
    _rgb(s.rgb, size=(64, 48))
    report = prepare(root, progress=False)
    assert [f.path for f in report.failures] == [str(s.rgb)]
    assert "64x48" in report.failures[0].message


def test_cli_exit_codes_and_summary(tmp_path, capsys):
    root = tmp_path / "cornell"
    build(root, corrupt_png=False)
    assert main([str(root), "--workers", "1", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "samples found:               3" in out
    assert "depth tiffs written:         3" in out
    assert "files that failed:           0" in out

    assert main([str(root), "--no-progress"]) == 0                     # default workers
    assert "depth tiffs already present: 3" in capsys.readouterr().out

    (root / "02" / "pcd0200r.png").write_bytes(b"not a png")
    assert main([str(root), "--workers", "1", "--no-progress"]) == 1
    out = capsys.readouterr().out
    assert f"{root / '02' / 'pcd0200r.png'}" in out


@pytest.mark.parametrize("case", ["missing", "empty", "file", "duplicate"])
def test_cli_bad_root(tmp_path, capsys, case):
    root = tmp_path / "cornell"
    if case == "empty":
        (root / "01").mkdir(parents=True)
    elif case == "file":
        root.write_text("")
    elif case == "duplicate":
        build(root / "a", corrupt_png=False)
        build(root / "b", corrupt_png=False)
    assert main([str(root), "--workers", "1", "--no-progress"]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith("error: ") and "Traceback" not in captured.err
    assert str(root) in captured.err
    assert captured.out == ""
    with pytest.raises((FileNotFoundError, cornell.CornellFormatError)):
        prepare(root, progress=False)


def test_cli_help_and_bad_arguments(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "ROOT" in out and "--overwrite" in out and "--workers" in out and "Exit status" in out
    for argv in ([], ["x", "--workers", "-1"], ["x", "--workers", "two"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2


def test_summary_truncates_long_id_lists():
    report = PrepareReport(root="/data", samples=30, no_positives=list(range(100, 125)),
                           failures=[Failure("/data/01/pcd0100r.png", "RGB image /data/01/pcd0100r.png\n is bad"),
                                     Failure("/data/01/pcd0101.txt", "disk error")])
    text = report.summary()
    assert "samples without positives:   25: pcd0100, pcd0101," in text
    assert "pcd0119, ... (5 more)" in text and "pcd0120" not in text
    assert "    RGB image /data/01/pcd0100r.png is bad\n" in text + "\n"
    assert "    /data/01/pcd0101.txt: disk error" in text
    assert report.exit_code == 1 and PrepareReport(root="/data").exit_code == 0


def test_z_txt_is_checked_and_summarised(tmp_path):
    """Issue #21: training reads z.txt whatever the split, so prepare checks it: a malformed line is a named
    failure; the summary counts the images it names and lists the samples it misses."""
    root = tmp_path / "cornell"
    samples = build(root, corrupt_png=False)
    ids = sorted(samples)
    report = prepare(root, progress=False)
    assert report.z_images == 0 and "z.txt object ids:            none (object-wise splits need one)" in report.summary()
    (root / "z.txt").write_text("".join(f"{i} {i % 7} mug white\n" for i in ids[:-1]))
    report = prepare(root, progress=False)
    assert report.z_images == len(ids) - 1 and report.z_missing == [ids[-1]]
    assert f"{len(ids) - 1} images; 1 sample(s) it does not name: pcd{ids[-1]:04d}" in report.summary()
    (root / "z.txt").write_text(f"{ids[0]} 3 mug white\nnot a line\n")
    report = prepare(root, progress=False)
    bad = [f for f in report.failures if f.path == str(root / "z.txt")]
    assert len(bad) == 1 and "z.txt:2: expected 'image_id object_id description background'" in bad[0].line()
    assert report.exit_code == 1
