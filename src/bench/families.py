"""Speed of the model families, in one run: ``python -m src.bench families [options]``.

(a) **Training throughput** of the dense networks (GR-ConvNet by default):
    images per second of one optimisation step (forward, the dense loss against
    rasterised targets, backward, Adam) at batch ``--batch`` and input
    ``--input-size``, in fp32 with the default (contiguous) memory format, in
    fp32 with channels_last, and in bf16 autocast with channels_last (CPUs
    with AVX-512 BF16 / AMX run bf16 matrix units). Median of ``--steps``
    timed steps after two warm-up steps, on random views (speed does not
    depend on the pixels).
(b) **Batch-1 latency of every family**, as :mod:`src.latency` measures it
    (a real synthetic 640 x 480 RGB-D frame through :class:`src.inference.Detector`:
    preprocessing, forward, decode), fp32 and bf16, eager.

``add_families_parser(subparsers)`` registers the command in ``src.bench``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from ..data.view import View
from ..latency import build_model, frame, measure, print_row
from ..models.dense import DenseGraspModule
from ..models.dense_nets import build_dense_net, net_options
from .common import positive_int, print_machine

DEFAULT_NETS = ("grconvnet",)
DEFAULT_LATENCY = ("alexnet", "efficientnet_lite0", "dense:grconvnet:rgbd4", "dense:unet:rgbd4",
                   "dense:ggcnn:only1", "dense:efficientnet_lite0:blue")
TRAIN_VARIANTS = (("fp32", False, False), ("fp32-channels_last", False, True), ("bf16-channels_last", True, True))


def add_families_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("families", help="dense training throughput fp32 vs bf16 + batch-1 latency of "
                                               "every family", description=__doc__.split("\n\n")[0])
    p.add_argument("--nets", nargs="+", default=list(DEFAULT_NETS), help="dense networks for (a)")
    p.add_argument("--channels", type=positive_int, default=32, help="network width for (a) (GR-ConvNet: 32)")
    p.add_argument("--batch", type=positive_int, default=16)
    p.add_argument("--input-size", type=positive_int, default=224)
    p.add_argument("--depth", default="rgbd4", help="depth placement of (a) (default rgbd4: RGB-D)")
    p.add_argument("--steps", type=positive_int, default=5, help="timed steps per variant")
    p.add_argument("--latency", nargs="+", default=list(DEFAULT_LATENCY),
                   help="models for (b), as for `src.bench latency --backbones`")
    p.add_argument("--latency-input-size", type=positive_int, default=224)
    p.add_argument("--runs", type=positive_int, default=15)
    p.add_argument("--warmup", type=positive_int, default=3)
    p.add_argument("--threads", type=positive_int, default=None)
    p.set_defaults(func=cmd_families)
    return p


def net_spec(net: str, channels: int) -> dict:
    """``model.net`` of the dense network ``net`` (trained from scratch), with width ``channels`` where it takes one."""
    return {"name": net, **({"channels": channels} if "channels" in net_options(net) else {})}


def train_throughput(net: str, channels: int, batch: int, size: int, depth: str, autocast: bool,
                     channels_last: bool, steps: int) -> float:
    """Images per second of one dense training step (median over ``steps``)."""
    torch.manual_seed(0)
    model = DenseGraspModule(net=net_spec(net, channels), backbone_autocast="on" if autocast else "off",
                             channels_last=channels_last,
                             preprocessing={"input_size": size, "crop_size": 300, "crop_center": "image",
                                            "depth": depth}).train()
    opt = torch.optim.Adam(model.parameters(), 1e-3)
    x = torch.randn(batch, model.view.in_channels, size, size)
    g = torch.tensor([size / 2, size / 2, 0.3, size / 4, size / 10])
    gts = torch.cat([g[None, None].repeat(batch, 1, 1), torch.full((batch, 4, 5), float("nan"))], 1)
    batch_ = {"x": x, "gts": gts, "grasp": gts[:, 0]}
    times = []
    for step in range(steps + 2):
        t = time.perf_counter()
        loss = model.loss(model(x), batch_)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if step >= 2:
            times.append(time.perf_counter() - t)
    return batch / float(np.median(times))


def cmd_families(args: argparse.Namespace) -> None:
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"(a) dense training throughput, images/s: batch {args.batch}, input {args.input_size}, depth={args.depth}, "
          f"width {args.channels}; median of {args.steps} steps after 2 warm-up")
    print(f"{'network':<12} {'params':>9}  " + "  ".join(f"{n:>19}" for n, _, _ in TRAIN_VARIANTS) + "   bf16/fp32")
    for net in args.nets:
        rates = [train_throughput(net, args.channels, args.batch, args.input_size, args.depth, ac, cl, args.steps)
                 for _, ac, cl in TRAIN_VARIANTS]
        params = sum(p.numel() for p in build_dense_net(net_spec(net, args.channels),
                                                        View(depth=args.depth).in_channels).parameters())
        print(f"{net:<12} {params / 1e6:>8.2f}M  " + "  ".join(f"{r:>19.1f}" for r in rates)
              + f"   {rates[2] / rates[0]:>8.2f}x", flush=True)
    print()
    print(f"(b) batch-1 latency (ms) per family, input {args.latency_input_size}, crop 300, image-centre crop; "
          f"{args.runs} runs after {args.warmup} warm-up")
    rgb, depth = frame()
    rows = []
    for spec in args.latency:
        model = build_model(spec, args.latency_input_size, 300, "blue")
        for r in measure(model, rgb, depth, ["fp32-eager", "bf16-eager"], args.runs, args.warmup):
            rows.append({"backbone": spec, **r})
            print_row(rows[-1], header=len(rows) == 1)
        del model
    print()
    print_machine()
