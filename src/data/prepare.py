"""Prepare and check a Cornell Grasp Dataset folder: ``python -m src.data.prepare ROOT``.

For every sample found under ``ROOT`` (see :func:`src.data.cornell.discover`)
this writes the missing depth image ``pcdNNNNd.tiff`` from the point cloud
``pcdNNNN.txt`` (metres, float32, holes filled; written atomically, so an
interrupted run never leaves half a tiff) and validates the sample: both
rectangle files parse, the RGB image decodes and the depth is readable.
An existing tiff is never replaced unless ``--overwrite`` is given.

Exit status: 0 when every file is fine, 1 when some file failed (all the
others are still processed), 2 when ``ROOT`` is not a Cornell data set folder.
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import cv2

from . import cornell
from .cornell import CornellSample
from .io import DataFormatError
from ..utils import LiveBar

log = logging.getLogger(__name__)

#: how many ids of samples without positive rectangles the summary lists
MAX_LISTED_IDS = 20


@dataclass(frozen=True)
class Failure:
    """One file that could not be read or written, and why."""

    path: str
    message: str

    def line(self) -> str:
        """The failure on one line, naming the file."""
        msg = " ".join(self.message.split())
        return msg if self.path in msg else f"{self.path}: {msg}"


@dataclass
class SampleResult:
    """What checking one sample found (returned by the worker processes)."""

    id: int
    tiff: str | None = None             # "written", "present", or None when the depth failed
    positives: int | None = None        # None when the positive file failed
    nan_dropped: dict[str, int] = field(default_factory=dict)   # label file -> NaN rectangles dropped
    other_dropped: dict[str, int] = field(default_factory=dict)  # label file -> degenerate or off-image ones
    failures: list[Failure] = field(default_factory=list)


@dataclass
class PrepareReport:
    """The outcome of :func:`prepare` over a whole data set."""

    root: str
    samples: int = 0
    tiffs_written: int = 0
    tiffs_present: int = 0
    nan_dropped: int = 0                                     # NaN rectangles dropped, all files
    nan_files: list[str] = field(default_factory=list)       # label files that had some
    other_dropped: int = 0                                   # degenerate or off-image rectangles dropped
    other_files: list[str] = field(default_factory=list)
    no_positives: list[int] = field(default_factory=list)    # ids of samples with no positive rectangle
    failures: list[Failure] = field(default_factory=list)
    z_images: int = 0                                        # images z.txt gives an object id
    z_missing: list[int] = field(default_factory=list)       # samples z.txt does not name (when it exists)

    @property
    def ok(self) -> bool:
        return not self.failures

    @property
    def exit_code(self) -> int:
        return 0 if self.ok else 1

    def add(self, result: SampleResult) -> None:
        if result.tiff == "written":
            self.tiffs_written += 1
        elif result.tiff == "present":
            self.tiffs_present += 1
        if result.positives == 0:
            self.no_positives.append(result.id)
        for path, n in result.nan_dropped.items():
            if n:
                self.nan_dropped += n
                self.nan_files.append(path)
        for path, n in result.other_dropped.items():
            if n:
                self.other_dropped += n
                self.other_files.append(path)
        self.failures.extend(result.failures)

    def summary(self) -> str:
        """The human-readable summary the command line prints."""
        lines = [
            f"Cornell data set at {self.root}",
            f"  samples found:               {self.samples}",
            f"  depth tiffs written:         {self.tiffs_written}",
            f"  depth tiffs already present: {self.tiffs_present}",
            f"  NaN rectangles dropped:      {self.nan_dropped} (in {len(self.nan_files)} file"
            f"{'' if len(self.nan_files) == 1 else 's'})",
            f"  degenerate or off-image rectangles dropped: {self.other_dropped} (in {len(self.other_files)} file"
            f"{'' if len(self.other_files) == 1 else 's'}{': ' + ', '.join(self.other_files[:MAX_LISTED_IDS]) if self.other_files else ''})",
        ]
        ids = [f"pcd{i:04d}" for i in self.no_positives]
        listed = ", ".join(ids[:MAX_LISTED_IDS])
        if len(ids) > MAX_LISTED_IDS:
            listed += f", ... ({len(ids) - MAX_LISTED_IDS} more)"
        lines.append(f"  samples without positives:   {len(ids)}" + (f": {listed}" if ids else ""))
        z = "none (object-wise splits need one)" if not self.z_images else f"{self.z_images} images"
        if self.z_missing:
            z += (f"; {len(self.z_missing)} sample(s) it does not name: "
                  + ", ".join(f"pcd{i:04d}" for i in self.z_missing[:MAX_LISTED_IDS])
                  + (f", ... ({len(self.z_missing) - MAX_LISTED_IDS} more)" if len(self.z_missing) > MAX_LISTED_IDS else ""))
        lines.append(f"  z.txt object ids:            {z}")
        lines.append(f"  files that failed:           {len(self.failures)}")
        lines.extend(f"    {f.line()}" for f in self.failures)
        return "\n".join(lines)


# --------------------------------------------------------------------------
# One sample
# --------------------------------------------------------------------------

def _message(exc: BaseException) -> str:
    """An exception as one line; the type is added when the message alone is not self-explanatory."""
    if isinstance(exc, (DataFormatError, FileNotFoundError)):
        text = str(exc)
    elif isinstance(exc, OSError):
        text = f"{exc.strerror or exc}" + (f" ({exc.filename})" if exc.filename else "")
    else:
        text = f"{type(exc).__name__}: {exc}"
    return " ".join(text.split()) or type(exc).__name__


def process_sample(sample: CornellSample, overwrite: bool = False) -> SampleResult:
    """Write the sample's missing depth tiff and check all its files; never raises for a bad file."""
    result = SampleResult(sample.id)

    def fail(path: Path, exc: BaseException | str) -> None:
        result.failures.append(Failure(str(path), exc if isinstance(exc, str) else _message(exc)))

    for path, is_pos in ((sample.pos, True), (sample.neg, False)):
        try:
            rects = cornell.read_rectangles(path, cornell.png_size(sample.rgb))
        except Exception as exc:  # noqa: BLE001 - one bad file must not stop the others
            fail(path, exc)
            continue
        result.nan_dropped[str(path)] = rects.dropped_nan
        result.other_dropped[str(path)] = rects.dropped_degenerate + rects.dropped_outside
        if is_pos:
            result.positives = len(rects.corners)

    rgb_shape = None
    try:
        rgb_shape = cornell.load_rgb(sample.rgb).shape[:2]
    except Exception as exc:  # noqa: BLE001
        fail(sample.rgb, exc)

    depth = None
    tiff = sample.depth_tiff
    if tiff.is_file() and not overwrite:
        try:
            depth = cornell.load_depth(sample)
            result.tiff = "present"
        except Exception as exc:  # noqa: BLE001
            hint = (" (rerun with --overwrite to rebuild it from the point cloud)"
                    if sample.cloud.is_file() else "")
            fail(tiff, _message(exc) + hint)
    elif tiff.is_file() and not sample.cloud.is_file():
        fail(sample.cloud, f"point cloud {sample.cloud} is missing, so {tiff.name} cannot be rebuilt "
                           f"(--overwrite); the existing tiff was kept")
    else:
        try:
            depth = cornell.read_pcd_depth(sample.cloud)
        except Exception as exc:  # noqa: BLE001
            fail(sample.cloud, exc)
        else:
            try:
                cornell.write_depth_tiff(tiff, depth)
                result.tiff = "written"
            except Exception as exc:  # noqa: BLE001
                fail(tiff, f"cannot write depth tiff {tiff}: {_message(exc)}")

    if rgb_shape is not None and depth is not None and tuple(rgb_shape) != tuple(depth.shape):
        fail(sample.rgb, f"RGB image {sample.rgb} is {rgb_shape[1]}x{rgb_shape[0]} but its depth is "
                         f"{depth.shape[1]}x{depth.shape[0]}")
    return result


def _quiet_opencv() -> None:
    """Silence OpenCV's own stderr messages (a corrupt png is reported in the summary instead)."""
    try:
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_FATAL)
    except AttributeError:  # an OpenCV build without the logging utilities
        pass


def _init_worker(quiet_opencv: bool) -> None:
    # one OpenCV thread per process: the pool already uses the cores
    cv2.setNumThreads(1)
    if quiet_opencv:
        _quiet_opencv()


# --------------------------------------------------------------------------
# The whole data set
# --------------------------------------------------------------------------

def prepare(root: str | os.PathLike, overwrite: bool = False, workers: int = 1,
            progress: bool = True, quiet_opencv: bool = False) -> PrepareReport:
    """Write missing depth tiffs under ``root`` and validate every sample.

    ``workers`` > 1 parses point clouds in that many processes. ``quiet_opencv``
    hides OpenCV's stderr messages about undecodable images (in this process
    and the workers); the report lists those files anyway. Bad files are
    recorded in the report, not raised; a bad ``root`` raises what
    :func:`src.data.cornell.discover` raises (:class:`FileNotFoundError`, or
    :class:`~src.data.cornell.CornellFormatError` for a duplicated sample).
    """
    samples = cornell.discover(root)
    if quiet_opencv:
        _quiet_opencv()
    report = PrepareReport(root=str(Path(root).expanduser()), samples=len(samples))
    workers = max(1, min(int(workers), len(samples)))
    results: dict[int, SampleResult] = {}
    counts = {"written": 0, "failed": 0}
    with LiveBar(len(samples), "prepare", "sample", progress) as bar:
        def done(res: SampleResult) -> None:
            results[res.id] = res
            counts["written"] += res.tiff == "written"
            counts["failed"] += bool(res.failures)
            bar.set_postfix(counts, refresh=False)
            bar.update(1)

        if workers == 1:
            for sample in samples:
                done(process_sample(sample, overwrite))
        else:
            # 'spawn', not fork: a process forked while OpenCV's (or tqdm's) threads hold a lock
            # can hang forever in its first OpenCV call
            with ProcessPoolExecutor(max_workers=workers, initializer=_init_worker,
                                     initargs=(quiet_opencv,),
                                     mp_context=multiprocessing.get_context("spawn")) as pool:
                futures = {pool.submit(process_sample, s, overwrite): s for s in samples}
                try:
                    for fut in as_completed(futures):
                        sample = futures[fut]
                        try:
                            done(fut.result())
                        except Exception as exc:  # noqa: BLE001 - e.g. a worker killed for memory
                            res = SampleResult(sample.id)
                            res.failures.append(Failure(
                                str(sample.folder / sample.name),
                                f"worker process failed on {sample.name}: {_message(exc)}"))
                            done(res)
                except BaseException:
                    pool.shutdown(wait=True, cancel_futures=True)
                    raise
    for sample in samples:  # report in id order whatever order the workers finished in
        report.add(results[sample.id])
    # z.txt (image -> object, for object-wise splits): the source reads it at every training, whatever the split
    try:
        objects = cornell.read_object_ids(root)
    except Exception as exc:  # noqa: BLE001 - a bad z.txt is a failure of the report, not a crash
        z = next(iter(sorted(Path(root).rglob("z.txt"))), Path(root) / "z.txt")
        report.failures.append(Failure(str(z), _message(exc)))
    else:
        report.z_images = len(objects)
        report.z_missing = [s.id for s in samples if objects and s.id not in objects]
    return report


# --------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------

def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError("must be 0 (all CPUs) or more")
    return n or (os.cpu_count() or 1)


def build_parser() -> argparse.ArgumentParser:
    default_workers = min(2, os.cpu_count() or 1)
    parser = argparse.ArgumentParser(
        prog="python -m src.data.prepare",
        description=(
            "Prepare a Cornell Grasp Dataset folder: write each sample's missing depth image "
            "pcdNNNNd.tiff (metres, float32) from its point cloud pcdNNNN.txt, and check that "
            "every sample's rectangle files, RGB image and depth can be read. Prints a summary."),
        epilog=(
            "Exit status: 0 when every file is fine, 1 when some file failed (the others are "
            "still processed and listed), 2 when ROOT is not a Cornell data set folder. "
            "Tiffs are written atomically (temporary file, then rename), so the command can be "
            "interrupted and rerun safely."),
    )
    parser.add_argument("root", metavar="ROOT",
                        help="the unpacked data set: the folder holding 01/ .. 10/ (a flat folder or "
                             "one nested deeper, such as archive/01/..., works too)")
    parser.add_argument("--overwrite", action="store_true",
                        help="rebuild depth tiffs that already exist (default: keep them and only "
                             "check they can be read)")
    parser.add_argument("--workers", type=_workers, default=default_workers, metavar="N",
                        help="processes that parse point clouds in parallel; 0 means one per CPU "
                             f"(default: {default_workers})")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="also log each label file with NaN rectangles, and OpenCV's own messages")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        report = prepare(args.root, overwrite=args.overwrite, workers=args.workers,
                         progress=not args.no_progress, quiet_opencv=not args.verbose)
    except (OSError, DataFormatError) as exc:  # a bad ROOT (missing, empty, duplicated)
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; tiffs already written are complete, rerun to finish", file=sys.stderr)
        return 130
    print(report.summary())
    return report.exit_code


if __name__ == "__main__":
    sys.exit(main())
