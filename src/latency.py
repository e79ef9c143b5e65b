"""Real-time latency of the detector: ``python -m src.bench latency [options]``.

For each backbone, at batch 1 on a real synthetic 640 x 480 RGB-D frame
(:func:`src.data.synthetic.render`, rendered in memory), times the three
stages of a prediction as :mod:`src.predict` runs them:

* **preprocessing**: the label-free image-centre crop, :meth:`src.data.view.View.make`
  (one affine warp of RGB and depth, depth placement, per-channel min-max),
  to a tensor;
* **forward**: backbone + head;
* **decode**: Eq. 6 inverted and the rectangle mapped back to image pixels.

Each as the median and 95th percentile in ms over ``--runs`` runs after
``--warmup`` warm-up runs (the forward's minimum too: the least disturbed by
other load), and the end-to-end frames per second (1000 / median of the
per-run total). ``first_s`` is the first call (for ``compile``: the
compilation). The variants of a backbone are timed round-robin, so a change
of load on a shared machine hits them alike. Every stage is
:class:`src.inference.Detector`'s, the one inference path of the tools. Variants: fp32 and bf16 (CPU autocast)
x eager and :func:`torch.compile` (a variant that fails prints ``n/a``).
Weights are random (``pretrained=false``) except EfficientNet-Lite0, whose
ImageNet weights ship offline; weights do not change the speed.

``add_latency_parser(subparsers)`` registers the command in ``src.bench``.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
import time

import numpy as np
import torch

from .data.synthetic import render
from .cpu import cpu_bf16_supported, cpu_name
from .errors import ConfigError
from .inference import Detector
from .models import family_class
from .models.dense_nets import ENCODER_UNET, NO_BACKBONE, list_dense_nets

DEFAULT_BACKBONES = ("alexnet", "resnet50", "vgg19_bn", "efficientnet_lite0")
VARIANTS = ("fp32-eager", "bf16-eager", "fp32-compile", "bf16-compile")


def _positive(text: str) -> int:
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return v


def add_latency_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``latency`` on an ``argparse`` subparsers object; sets ``func``."""
    p = subparsers.add_parser("latency", help="batch-1 latency per backbone: preprocessing, forward, decode, FPS",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--backbones", nargs="+", default=list(DEFAULT_BACKBONES),
                   help="models: a backbone name (the regressor family), or FAMILY:NAME[:DEPTH], e.g. "
                        "dense:grconvnet:rgbd4 dense:ggcnn:only1 dense:efficientnet_lite0")
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    p.add_argument("--runs", type=_positive, default=30, help="timed runs per variant (default 30)")
    p.add_argument("--warmup", type=_positive, default=5, help="untimed warm-up runs (default 5)")
    p.add_argument("--input-size", type=_positive, default=224)
    p.add_argument("--crop-size", type=_positive, default=300)
    p.add_argument("--depth", default="blue", help="depth placement (default blue, the paper)")
    p.add_argument("--threads", type=_positive, default=None, help="torch threads (default: torch's)")
    p.add_argument("--image-id", type=int, default=100, help="synthetic frame id (default 100)")
    p.set_defaults(func=cmd_latency)
    return p


def frame(image_id: int = 100, seed: int = 0):
    sc = render(image_id, seed)
    return sc.rgb, sc.depth


def parse_spec(spec: str, depth: str) -> tuple[str, str, str]:
    """``NAME`` (a regressor backbone) or ``FAMILY:NAME[:DEPTH]`` -> ``(family, name, depth)``."""
    parts = spec.split(":")
    if len(parts) == 1:
        return "regressor", parts[0], depth
    if len(parts) in (2, 3):
        return parts[0], parts[1], parts[2] if len(parts) == 3 else depth
    raise argparse.ArgumentTypeError(f"model spec must be NAME or FAMILY:NAME[:DEPTH], got {spec!r}")


def build_model(spec: str, input_size: int, crop_size: int, depth: str):
    """A model of either family with random weights (EfficientNet-Lite0's ImageNet weights ship offline;
    weights do not change the speed), in eval mode, autocast off (the variants set the precision)."""
    family, name, depth = parse_spec(spec, depth)
    view = {"input_size": input_size, "crop_size": crop_size, "crop_center": "image", "depth": depth}
    kwargs = {"backbone": name, "pretrained": name == "efficientnet_lite0", "backbone_autocast": "off",
              "preprocessing": view}
    if family == "dense":       # dense:<net>:<depth>, or dense:<image backbone>:<depth> for encoder_unet over it
        scratch = name in list_dense_nets()
        kwargs.update(freeze=True, net=name if scratch else ENCODER_UNET, backbone=NO_BACKBONE if scratch else name)
    return family_class(family)(**kwargs).eval()


def _stats(ms: list[float]) -> tuple[float, float]:
    a = np.asarray(ms)
    return float(np.median(a)), float(np.percentile(a, 95))


class Variant:
    """One way of running the forward pass: ``fp32``/``bf16`` x eager/compiled, as a
    :class:`~src.inference.Detector` of the model."""

    def __init__(self, model, name: str):
        if name not in VARIANTS:
            raise ConfigError(f"unknown latency variant {name!r}; variants: {', '.join(VARIANTS)}")
        self.name = name
        precision, mode = name.split("-")
        amp = ((lambda: torch.autocast("cpu", dtype=torch.bfloat16)) if precision == "bf16"
               else contextlib.nullcontext)
        self.detector = Detector(model, forward=torch.compile(model) if mode == "compile" else model, amp=amp)
        self.times: dict[str, list[float]] = {"pre": [], "fwd": [], "dec": [], "total": []}
        self.first_s: float | None = None


def run_once(model, variant: Variant, rgb: np.ndarray, depth: np.ndarray) -> tuple[float, float, float]:
    """One prediction as :mod:`src.predict` makes it (image-centre crop); the three stage times in seconds."""
    lat = variant.detector.detect(rgb, depth, "image").latency_ms
    return (lat["center"] + lat["preprocess"]) / 1000, lat["forward"] / 1000, lat["decode"] / 1000


def measure(model, rgb: np.ndarray, depth: np.ndarray, variants: list[str], runs: int, warmup: int) -> list[dict]:
    """Per-stage median / p95 (ms) and end-to-end FPS of each variant.

    The variants are warmed up (compiled) first, then timed round-robin, one
    run of each in turn, so that a change in the machine's load hits them
    alike. A variant whose warm-up fails gets an ``error``.
    """
    ready, rows = [], {}
    for name in variants:
        try:
            v = Variant(model, name)
            t = time.perf_counter()
            run_once(model, v, rgb, depth)
            v.first_s = time.perf_counter() - t
            for _ in range(warmup - 1):
                run_once(model, v, rgb, depth)
            ready.append(v)
        except Exception as exc:  # torch.compile needs a compiler toolchain and may not support a model
            rows[name] = {"error": f"{type(exc).__name__}: {str(exc).splitlines()[0][:100] if str(exc) else ''}"}
    for _ in range(runs):
        for v in ready:
            pre, fwd, dec = run_once(model, v, rgb, depth)
            for key, val in (("pre", pre), ("fwd", fwd), ("dec", dec), ("total", pre + fwd + dec)):
                v.times[key].append(val * 1000)
    for v in ready:
        row = {}
        for key in ("pre", "fwd", "dec"):
            row[f"{key}_med"], row[f"{key}_p95"] = _stats(v.times[key])
        row["fwd_min"] = float(min(v.times["fwd"]))
        row["fps"] = 1000.0 / float(np.median(v.times["total"]))
        row["first_s"] = v.first_s
        rows[v.name] = row
    return [{"variant": name, **rows[name]} for name in variants]


def cmd_latency(args: argparse.Namespace) -> None:
    if args.threads:
        torch.set_num_threads(args.threads)
    rgb, depth = frame(args.image_id)
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    print(f"latency at batch 1: {rgb.shape[1]}x{rgb.shape[0]} synthetic RGB-D frame {args.image_id}, "
          f"input {args.input_size}, crop {args.crop_size}, depth={args.depth}, image-centre crop; "
          f"{args.runs} runs after {args.warmup} warm-up")
    print(f"cpu: {cpu_name()}; torch {torch.__version__}, {torch.get_num_threads()} threads "
          f"({usable} usable cores of {os.cpu_count()}); bf16 units (AVX-512 BF16 / AMX): "
          f"{'yes' if cpu_bf16_supported() else 'no (bf16 is emulated)'}")
    try:
        load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
        print(f"load average (1, 5, 15 min): {load} -- other processes share these cores: timings are indicative")
    except OSError:
        pass
    print()
    rows = []
    for name in args.backbones:
        model = build_model(name, args.input_size, args.crop_size, args.depth)
        for r in measure(model, rgb, depth, list(args.variants), args.runs, args.warmup):
            rows.append({"backbone": name, **r})
            print_row(rows[-1], header=len(rows) == 1)
        del model
    failures = [r for r in rows if "error" in r]
    if failures:
        print()
        for r in failures:
            print(f"n/a {r['backbone']} {r['variant']}: {r['error']}")


COLUMNS = (("backbone", "{:<18}"), ("variant", "{:<13}"), ("pre_med", "{:>8.2f}"), ("pre_p95", "{:>8.2f}"),
           ("fwd_med", "{:>8.2f}"), ("fwd_p95", "{:>8.2f}"), ("fwd_min", "{:>8.2f}"), ("dec_med", "{:>8.3f}"), ("dec_p95", "{:>8.3f}"),
           ("fps", "{:>7.1f}"), ("first_s", "{:>8.1f}"))


def print_row(row: dict, header: bool = False) -> None:
    """One table row (printed as it is measured); ``n/a`` for a variant that failed."""
    if header:
        names = [f"{k:>8}" if k not in ("backbone", "variant") else fmt.format(k) for k, fmt in COLUMNS]
        print("  ".join(names))
        print("  ".join("-" * len(n) for n in names))
    cells = []
    for key, fmt in COLUMNS:
        v = row.get(key)
        if v is None or (isinstance(v, float) and math.isnan(v)):
            width = len(fmt.format(0.0)) if key not in ("backbone", "variant") else 8
            cells.append("n/a".rjust(width))
        else:
            cells.append(fmt.format(v))
    print("  ".join(cells), flush=True)


def main(argv=None) -> int:
    """Stand-alone entry (``python -m src.latency``), the same as ``python -m src.bench latency``."""
    parser = argparse.ArgumentParser(prog="python -m src.latency")
    sub = parser.add_subparsers(dest="command", required=True)
    add_latency_parser(sub)
    args = parser.parse_args(["latency", *(argv if argv is not None else sys.argv[1:])])
    args.func(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
