"""Where :mod:`src.predict`'s frames come from: file pairs, a folder as it fills, a video device.

Every source is an iterable of :class:`Frame` (one RGB-D image, read) or of
the :class:`~src.errors.DataError` of a frame that could not be read; the
loop in :mod:`src.predict` reports an error and goes on with the next frame.

* :class:`FilePairs` (``rgb=FILE|DIR|GLOB [depth=...]``): the pairs of
  :func:`pair_inputs`, read one by one; an RGB image without its depth is an
  error in its turn.
* :class:`FolderWatch` (``rgb=watch:DIR|GLOB [depth=DIR|GLOB]``): the files
  already there, then each new one, paired by the same rules, polled every
  ``poll`` seconds. A pair is read once neither of its files has changed
  (size and modification time) for ``settle`` seconds and both look whole
  (a PNG's ``IEND``, a JPEG's end marker, a ``.npy``'s length); one that
  fails to decode while it may still grow is retried when it changes, and
  reported only after ``complete_timeout`` seconds without a change. So a
  file still being written, even by a writer that pauses, is not read
  half-way; a file written again later is predicted again. An RGB image still without its depth when the watch ends is
  reported. Ends after ``idle_timeout`` seconds without a new file (never
  when ``None``).
* :class:`VideoFrames` (``rgb=video:N`` for device ``N``, or ``video:PATH|URL``
  for anything ``cv2.VideoCapture`` opens): RGB only, so only for checkpoints
  whose depth placement is ``none`` (and neither ``crop_center=depth`` nor
  camera-frame output). RGB-D cameras (ROS, RealSense, Kinect) write their
  pairs into a folder that ``watch:`` reads.
"""

from __future__ import annotations

import glob as globlib
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Sequence

import cv2
import numpy as np

from .data.rgbd import DEPTH_EXTS, RGB_EXTS, read_depth, read_rgb
from .errors import DataError

WATCH, VIDEO = "watch:", "video:"


class PredictError(DataError):
    """A bad input the user can fix; the message names the file."""


# --------------------------------------------------------------------------
# Pairing RGB with depth
# --------------------------------------------------------------------------

def _is_pattern(spec: str) -> bool:
    return any(c in spec for c in "*?[")


def _listing(spec: str, exts: Sequence[str], what: str, allow_empty: bool = False) -> list[Path]:
    if _is_pattern(spec):
        files = [Path(p) for p in sorted(globlib.glob(spec)) if Path(p).is_file()]
    elif Path(spec).is_dir():
        files = sorted(p for p in Path(spec).iterdir() if p.is_file() and p.suffix.lower() in exts)
    else:
        raise PredictError(f"{what} {spec} does not exist")
    if not files and not allow_empty:
        raise PredictError(f"no {what} files match {spec}")
    return files


def _cornell_depth(rgb: Path) -> Path | None:
    """``<stem>d.<ext>`` beside a Cornell-style ``<stem>r.<ext>``."""
    if not rgb.stem.endswith("r"):
        return None
    for ext in (".tiff", ".tif", ".png", ".npy"):
        cand = rgb.with_name(rgb.stem[:-1] + "d" + ext)
        if cand.is_file():
            return cand
    return None


def _cornell_rgbs(files: list[Path]) -> list[Path]:
    return [p for p in files if p.stem.endswith("r") and p.suffix.lower() != ".npy"]


def pair_files(rgbs: list[Path], depths: list[Path] | None, depth_spec: str | None
               ) -> tuple[list[tuple[Path, Path]], dict[Path, str]]:
    """Pairs of listed files, and for each RGB image without a single depth, why. ``depths=None``:
    Cornell naming, the ``<stem>d.<ext>`` beside each ``<stem>r.<ext>``; else matched by file stem, then by
    Cornell stem."""
    pairs, unmatched = [], {}
    if depths is None:
        for p in rgbs:
            d = _cornell_depth(p)
            if d is None:
                unmatched[p] = f"RGB image {p} has no depth beside it ({p.stem[:-1]}d.tiff/.tif/.png/.npy)"
            else:
                pairs.append((p, d))
        return pairs, unmatched
    by_stem: dict[str, list[Path]] = {}
    by_cornell: dict[str, list[Path]] = {}
    for d in depths:
        by_stem.setdefault(d.stem, []).append(d)
        if d.stem.endswith("d"):
            by_cornell.setdefault(d.stem[:-1], []).append(d)
    rgb_set = set(rgbs)
    for p in rgbs:
        cands = [d for d in by_stem.get(p.stem, []) if d not in rgb_set]
        if not cands and p.stem.endswith("r"):
            cands = by_cornell.get(p.stem[:-1], [])
        if not cands:
            unmatched[p] = f"RGB image {p} has no depth of the same stem in {depth_spec}"
        elif len(cands) > 1:
            unmatched[p] = f"RGB image {p} matches several depth files: {', '.join(map(str, cands))}"
        else:
            pairs.append((p, cands[0]))
    return pairs, unmatched


def pair_inputs(rgb: str, depth: str | None) -> tuple[list[tuple[Path, Path]], list[str]]:
    """``(rgb, depth)`` file pairs from files, folders or globs (rules in :mod:`src.predict`),
    and a message for each RGB image of a folder or pattern that has no single depth to pair with.

    A single file that cannot be paired, or a folder or pattern with no RGB image at all, raises
    :class:`PredictError`: there is nothing to go on with."""
    rgb, depth = str(rgb), (None if depth in (None, "") else str(depth))
    single = not _is_pattern(rgb) and not Path(rgb).is_dir()
    if single:
        r = Path(rgb)
        if not r.is_file():
            raise PredictError(f"RGB image {r} does not exist")
        if depth is None:
            d = _cornell_depth(r)
            if d is None:
                raise PredictError(f"no depth given for {r}: pass depth=FILE (or name them <stem>r.png / "
                                   f"<stem>d.tiff side by side)")
            return [(r, d)], []
        if _is_pattern(depth) or Path(depth).is_dir():
            raise PredictError(f"rgb={rgb} is one file but depth={depth} is a folder or pattern")
        return [(r, Path(depth))], []
    if depth is None:
        rgbs = _cornell_rgbs(_listing(rgb, RGB_EXTS, "RGB"))
        if not rgbs:
            raise PredictError(f"no Cornell-style <stem>r.png images in {rgb}; pass depth=DIR|GLOB to pair by stem")
        pairs, unmatched = pair_files(rgbs, None, None)
    else:
        if not (_is_pattern(depth) or Path(depth).is_dir()):
            raise PredictError(f"rgb={rgb} is a folder or pattern but depth={depth} is not")
        pairs, unmatched = pair_files(_listing(rgb, RGB_EXTS, "RGB"), _listing(depth, DEPTH_EXTS, "depth"), depth)
    return pairs, list(unmatched.values())


# --------------------------------------------------------------------------
# Frames
# --------------------------------------------------------------------------

@dataclass
class Frame:
    """One image to predict on: RGB, depth in metres (holes filled) and where the depth was valid."""

    name: str                        # the stem of the outputs
    rgb: np.ndarray                  # H x W x 3 uint8
    depth: np.ndarray                # H x W float32 metres, holes filled (zeros for RGB-only video)
    valid: np.ndarray | None         # H x W bool, the measured (not filled) depth; None: no depth
    depth_info: dict
    rgb_source: str
    depth_source: str | None
    read_ms: float
    arrived: float | None = None     # time.time() when the frame was written or captured
    inputs: tuple[Path, ...] = field(default_factory=tuple)


def read_pair(rgb_path: Path, depth_path: Path, depth_scale: float, arrived: float | None = None) -> Frame:
    """Read one RGB-D pair (a bad file raises :class:`~src.errors.DataError` naming it)."""
    t0 = time.perf_counter()
    try:
        rgb = read_rgb(rgb_path)
    except FileNotFoundError as exc:
        raise PredictError(str(exc)) from None
    depth, info, valid = read_depth(depth_path, depth_scale)
    if rgb.shape[:2] != depth.shape[:2]:
        raise PredictError(f"RGB image {rgb_path} is {rgb.shape[1]}x{rgb.shape[0]} but depth image {depth_path} "
                           f"is {depth.shape[1]}x{depth.shape[0]}; they must have the same size")
    read_ms = round((time.perf_counter() - t0) * 1000, 3)
    return Frame(rgb_path.stem, rgb, depth, valid, info, str(rgb_path), str(depth_path), read_ms, arrived,
                 (rgb_path, depth_path))


class Frames:
    """A source of frames: iterate it for :class:`Frame` or a frame's :class:`~src.errors.DataError`."""

    unit = "frames"
    stopped_because = ""

    def check(self, needs_depth: bool) -> None:
        """Refuse, before the first frame, a source that cannot give what the prediction needs."""

    def __iter__(self) -> Iterator[Frame | DataError]:
        raise NotImplementedError


class FilePairs(Frames):
    """The pairs of files, folders or globs (:func:`pair_inputs`), read in turn."""

    unit = "images"

    def __init__(self, rgb: str, depth: str | None, depth_scale: float):
        self.pairs, self.unmatched = pair_inputs(rgb, depth)
        self.depth_scale = depth_scale
        stems = [p.stem for p, _ in self.pairs]
        dup = sorted({s for s in stems if stems.count(s) > 1})
        if dup:
            raise PredictError(f"several RGB images share the stem(s) {', '.join(dup)}; their outputs would collide")

    def __iter__(self) -> Iterator[Frame | DataError]:
        for message in self.unmatched:
            yield PredictError(message)
        for rgb_path, depth_path in self.pairs:
            try:
                yield read_pair(rgb_path, depth_path, self.depth_scale)
            except DataError as exc:
                yield exc


PNG_SIGNATURE, PNG_END = b"\x89PNG\r\n\x1a\n", b"\x00\x00\x00\x00IEND\xaeB`\x82"


def looks_complete(path: Path) -> bool:
    """Whether ``path`` holds a whole file of its format, by its structure alone (no decoding): a PNG ends
    with its ``IEND`` chunk, a JPEG with its end-of-image marker, a ``.npy`` is as long as its header's shape
    and dtype say. Other formats (TIFF, EXR) cannot be told so cheaply: True, and the decode decides."""
    suffix = path.suffix.lower()
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            head = fh.read(16)
            if suffix == ".png":
                fh.seek(max(0, size - len(PNG_END)))
                return head.startswith(PNG_SIGNATURE) and fh.read() == PNG_END
            if suffix in (".jpg", ".jpeg"):
                fh.seek(max(0, size - 2))
                return head.startswith(b"\xff\xd8") and fh.read() == b"\xff\xd9"
            if suffix == ".npy":
                fh.seek(0)
                fmt = np.lib.format
                version = fmt.read_magic(fh)
                read_header = fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0
                shape, _, dtype = read_header(fh)
                return size >= fh.tell() + int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    except (OSError, ValueError):
        return False
    return True


class FolderWatch(Frames):
    """A folder read as it fills (module docstring).

    A pair is read once both of its files have kept their size and modification time for ``settle``
    seconds and look complete (:func:`looks_complete`). A writer that pauses longer than that mid-file is
    still not read half-way: a pair that looks incomplete, or fails to decode, is waited for until it
    changes again, and reported as failed only once it has not changed for ``complete_timeout`` seconds
    (or when the watch ends).
    """

    def __init__(self, rgb: str, depth: str | None, depth_scale: float, poll: float = 0.05,
                 idle_timeout: float | None = None, settle: float = 0.2, complete_timeout: float = 3.0):
        self.rgb, self.depth = rgb, (None if depth in (None, "") else str(depth).removeprefix(WATCH))
        for spec, what in ((self.rgb, "watched RGB folder"), (self.depth, "watched depth folder")):
            if spec is not None and not _is_pattern(spec) and not Path(spec).is_dir():
                raise PredictError(f"{what} {spec} does not exist (watch: reads a folder or a glob)")
        self.depth_scale, self.poll, self.idle_timeout = depth_scale, max(0.001, float(poll)), idle_timeout
        if not (float(settle) >= 0 and float(complete_timeout) >= float(settle)):
            raise PredictError(f"watch_settle={settle} and watch_complete_timeout={complete_timeout}: need "
                               "0 <= watch_settle <= watch_complete_timeout (seconds)")
        self.settle, self.complete_timeout = float(settle), float(complete_timeout)
        self._done: dict[Path, tuple] = {}          # rgb -> signature of the pair when it was read (or reported)
        self._since: dict[Path, tuple] = {}         # rgb -> (signature, when it was first seen unchanged)
        self._failed: dict[Path, tuple] = {}        # rgb -> signature whose decode failed while still young
        self._waiting: dict[Path, str] = {}
        self._pairs: dict[Path, Path] = {}          # rgb -> its depth, as last listed

    def folders(self) -> list[Path]:
        """The folders read (a glob's own folder)."""
        return [Path(s) if not _is_pattern(s) else Path(s).parent for s in (self.rgb, self.depth) if s]

    @staticmethod
    def _signature(paths) -> tuple | None:
        try:
            return tuple((st.st_size, st.st_mtime_ns) for st in (os.stat(p) for p in paths))
        except OSError:
            return None

    def _young(self, r: Path, now: float) -> bool:
        """Whether ``r``'s pair changed less than ``complete_timeout`` seconds ago (it may still grow)."""
        return now - self._since[r][1] < self.complete_timeout

    def _ready(self, now: float) -> tuple[list[tuple[Path, Path, tuple]], tuple]:
        rgbs = _listing(self.rgb, RGB_EXTS, "RGB", allow_empty=True)
        if self.depth is None:
            rgbs, depths = _cornell_rgbs(rgbs), None
        else:
            depths = _listing(self.depth, DEPTH_EXTS, "depth", allow_empty=True)
        pairs, self._waiting = pair_files(rgbs, depths, self.depth)
        self._pairs = dict(pairs)
        ready, seen = [], []
        for r, d in pairs:
            sig = self._signature((r, d))
            seen.append((r, sig))
            if sig is None or self._done.get(r) == sig:
                continue
            if self._since.get(r, (None,))[0] != sig:       # new, or changed since the previous poll
                self._since[r] = (sig, now)
                continue
            if now - self._since[r][1] < self.settle:
                continue
            young = self._young(r, now)
            if young and (self._failed.get(r) == sig or not (looks_complete(r) and looks_complete(d))):
                continue                                    # incomplete as it stands: wait for the rest
            ready.append((r, d, sig))
        return ready, tuple(seen) + tuple(sorted(self._waiting))

    def _read(self, r: Path, d: Path, sig: tuple, now: float, final: bool = False) -> Frame | DataError | None:
        """The pair's frame or error; None (and retried later) when it failed while it may still grow."""
        try:
            frame = read_pair(r, d, self.depth_scale, max(st[1] for st in sig) / 1e9)
        except DataError as exc:
            if not final and self._young(r, now):
                self._failed[r] = sig
                return None
            frame = exc
        self._done[r] = sig
        self._failed.pop(r, None)
        return frame

    def __iter__(self) -> Iterator[Frame | DataError]:
        last_change, state = time.monotonic(), None
        while True:
            now = time.monotonic()
            ready, now_state = self._ready(now)
            if now_state != state:
                state, last_change = now_state, now
            for r, d, sig in ready:
                item = self._read(r, d, sig, now)
                if item is not None:
                    yield item
                    last_change = time.monotonic()
            if self.idle_timeout is not None and time.monotonic() - last_change > float(self.idle_timeout):
                self.stopped_because = f"no new frame for {float(self.idle_timeout):g} s"
                break
            time.sleep(self.poll)
        # the end: a pair still waited for is read as it is now (and reported if it still fails)
        for r, (sig, _) in list(self._since.items()):
            d = self._pairs.get(r)
            if d is not None and self._done.get(r) != sig and self._signature((r, d)) == sig:
                yield self._read(r, d, sig, time.monotonic(), final=True)
        for message in self._waiting.values():
            yield PredictError(f"{message} (still none when the watch ended)")


class VideoFrames(Frames):
    """RGB frames from ``cv2.VideoCapture``: a device index, a video file or a stream URL (module docstring)."""

    def __init__(self, spec: str, poll: float = 0.05, idle_timeout: float | None = None):
        self.spec = spec
        self.source: int | str = int(spec) if spec.isdigit() else spec
        self.is_file = isinstance(self.source, str) and Path(spec).is_file()
        self.poll, self.idle_timeout = max(0.001, float(poll)), idle_timeout

    def check(self, needs_depth: bool) -> None:
        if needs_depth:
            raise PredictError(f"rgb=video:{self.spec} gives RGB frames only, and this prediction needs depth (the "
                               f"checkpoint's depth placement, crop_center=depth or camera-frame output): write "
                               f"the camera's RGB-D pairs into a folder and read it with rgb=watch:DIR")

    def __iter__(self) -> Iterator[Frame | DataError]:
        cap = cv2.VideoCapture(self.source)
        if not cap.isOpened():
            raise PredictError(f"OpenCV cannot open the video source {self.spec!r} (a device index, a video "
                               f"file or a stream URL)")
        n, last = 0, time.monotonic()
        try:
            while True:
                t0 = time.perf_counter()
                ok, bgr = cap.read()
                if not ok or bgr is None:
                    if self.is_file:
                        self.stopped_because = "end of the video file"
                        break
                    if self.idle_timeout is not None and time.monotonic() - last > float(self.idle_timeout):
                        self.stopped_because = f"no frame for {float(self.idle_timeout):g} s"
                        break
                    time.sleep(self.poll)
                    continue
                arrived, last, n = time.time(), time.monotonic(), n + 1
                rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
                depth = np.zeros(rgb.shape[:2], np.float32)     # the checkpoint does not look at it
                yield Frame(f"frame_{n:06d}", rgb, depth, None, {"units": "none (RGB-only video)"},
                            f"video:{self.spec}#{n}", None, round((time.perf_counter() - t0) * 1000, 3), arrived)
        finally:
            cap.release()


def open_frames(rgb: str, depth: str | None, depth_scale: float, poll: float = 0.05,
                idle_timeout: float | None = None, settle: float = 0.2, complete_timeout: float = 3.0) -> Frames:
    """The source that ``rgb=`` names (module docstring)."""
    rgb = str(rgb)
    if rgb.startswith(WATCH):
        return FolderWatch(rgb[len(WATCH):], depth, depth_scale, poll, idle_timeout, settle, complete_timeout)
    if rgb.startswith(VIDEO):
        if depth not in (None, ""):
            raise PredictError(f"rgb={rgb} reads RGB only; depth={depth} cannot be paired with video frames")
        return VideoFrames(rgb[len(VIDEO):], poll, idle_timeout)
    if depth is not None and str(depth).startswith(WATCH):
        raise PredictError(f"depth={depth} is a watched folder but rgb={rgb} is not: use rgb=watch:... too")
    return FilePairs(rgb, depth, depth_scale)
