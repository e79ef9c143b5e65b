"""Where a training step's time goes, against the machine's own peak: ``python -m src.bench step``.

For each recipe (any training command line's overrides, e.g. ``experiment=quickstart`` or
``experiment=cornell_quick data.root=...``), on its real data pipeline and model:

* **data**: the time to make one training batch, measured alone (the loader's own iteration, without the
  thread that makes batches ahead: decode is done at setup, so this is the warp, the depth placement and
  the normalisation of every view);
* **fwd+bwd**: forward, loss and backward on a batch already made;
* **step**: the step as trained: the next batch from the loader (made ahead in a thread where the recipe's
  ``data.prefetch`` says so, :mod:`src.data.prefetch`), forward, loss, backward, optimiser;
* **wait**: the share of the step spent waiting for its batch: the step less the same step on a batch
  already made (forward, loss, backward, optimiser), over the step; without the thread this is about
  data / step, with it only what the thread could not hide;
* **GFLOP/view**: forward and backward, counted by :class:`torch.utils.flop_counter.FlopCounterMode`;
* **GFLOP/s**: achieved by fwd+bwd, and as a share of the measured peak below.

The peak is measured here, on this machine: a 2048 x 2048 matmul and a 3 x 3 convolution (64 -> 64
channels at 56 x 56, batch 32, channels_last), in fp32 and, where the CPU has bf16 units, in bf16. The
machine's CPU model and flags (AVX2, AVX-512, AVX-512 BF16, AMX) are printed first.
"""

from __future__ import annotations

import argparse
import time

import torch
import torch.nn.functional as F
from torch.utils.flop_counter import FlopCounterMode

from ..build import build_datamodule, build_module
from ..cpu import cpu_bf16_supported, cpu_flags
from .common import compose_train, median_time, positive_int, print_machine

DEFAULT_RECIPES = ("experiment=quickstart",)


def add_step_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("step", help="data / forward+backward / step times, FLOPs and the share of the "
                                           "machine's peak, per recipe", description=__doc__.split("\n\n")[0])
    p.add_argument("--recipe", action="append", default=None, metavar="OVERRIDES",
                   help="one recipe: training overrides in one string, e.g. 'experiment=cornell_quick "
                        "data.root=DIR depth=none' (repeat for several; default: the quickstart)")
    p.add_argument("--steps", type=positive_int, default=6, help="timed steps per recipe (after 2 warm-up)")
    p.add_argument("--threads", type=positive_int, default=None, help="torch threads (default: all cores)")
    p.add_argument("--no-peak", action="store_true", help="skip the peak measurements")
    p.add_argument("--compile", action="store_true",
                   help="also time each recipe with its network under torch.compile (the first step's compile "
                        "time is printed; the project does not compile for training: it lost on this CPU)")
    p.set_defaults(func=cmd_step)
    return p


def peak_gflops(bf16: bool) -> dict[str, float]:
    """GFLOP/s of a large matmul and a large 3x3 convolution (forward), fp32 and bf16 if ``bf16``."""
    out: dict[str, float] = {}
    n = 2048
    a, b = torch.randn(n, n), torch.randn(n, n)
    x = torch.randn(32, 64, 56, 56).contiguous(memory_format=torch.channels_last)
    w = torch.randn(64, 64, 3, 3).contiguous(memory_format=torch.channels_last)
    conv_flops = 2 * 32 * 64 * 56 * 56 * 64 * 9
    dtypes = [("fp32", torch.float32)] + ([("bf16", torch.bfloat16)] if bf16 else [])
    with torch.inference_mode():
        for name, dt in dtypes:
            aa, bb, xx, ww = a.to(dt), b.to(dt), x.to(dt), w.to(dt)
            out[f"matmul {name}"] = 2 * n ** 3 / median_time(lambda: aa @ bb, 5) / 1e9
            out[f"conv3x3 {name}"] = conv_flops / median_time(lambda: F.conv2d(xx, ww, padding=1), 5) / 1e9
    return out


def flops_per_view(model, batch: dict) -> float:
    """Forward + loss + backward FLOPs of one view (the batch's count divided by its size)."""
    counter = FlopCounterMode(display=False)
    with counter:
        loss = model.loss(model(batch["x"]), batch)
        loss.backward()
    model.zero_grad(set_to_none=True)
    return counter.get_total_flops() / len(batch["x"])


def measure_recipe(overrides: list[str], steps: int, compiled: bool = False) -> dict:
    """The step's parts for one recipe, on its own data module and model (see the module docstring);
    ``compiled``: the network under ``torch.compile``, its first (compiling) step timed apart."""
    cfg = compose_train(overrides)
    model = build_module(cfg).train()
    if compiled:
        model.net = torch.compile(model.net)
    dm = build_datamodule(cfg)
    dm.setup("fit")
    plain = dm.train_dataloader(prefetch=0)
    loader = dm.train_dataloader()

    def forever(loader):      # epoch after epoch, however short the recipe's epochs are
        while True:
            yield from loader

    alone = forever(plain)
    batches = [next(alone) for _ in range(2)]
    bs = len(batches[0]["x"])
    # data alone: the loader's next batch, made when asked for, with nothing else running
    t0 = time.perf_counter()
    for _ in range(steps):
        next(alone)
    data_s = (time.perf_counter() - t0) / steps
    del alone
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-3)

    def fwd_bwd(batch):
        loss = model.loss(model(batch["x"]), batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        return loss

    t0 = time.perf_counter()
    fwd_bwd(batches[0])
    first_s = time.perf_counter() - t0
    fb_s = median_time(lambda: fwd_bwd(batches[0]), steps, warmup=1)

    def compute():
        fwd_bwd(batches[0])
        opt.step()

    compute_s = median_time(compute, steps, warmup=1)
    it = forever(loader)

    def full_step():
        batch = next(it)
        fwd_bwd(batch)
        opt.step()

    step_s = median_time(full_step, steps, warmup=1)
    flops = flops_per_view(model, batches[0])
    return {"recipe": (" ".join(overrides) or "(defaults)") + (" (compiled)" if compiled else ""),
            "first_s": first_s, "batch": bs, "input": int(dm.input_size),
            "params": sum(p.numel() for p in model.parameters()), "bf16": bool(getattr(model, "autocast", False)),
            "data_ms": data_s * 1e3, "fb_ms": fb_s * 1e3, "step_ms": step_s * 1e3, "compute_ms": compute_s * 1e3,
            "prefetch": int(getattr(loader, "prefetch", 0)),
            "wait": max(0.0, step_s - compute_s) / step_s if step_s > 0 else float("nan"), "views_s": bs / step_s,
            "gflop_view": flops / 1e9, "gflops": flops * bs / fb_s / 1e9}


def cmd_step(args: argparse.Namespace) -> None:
    if args.threads:
        torch.set_num_threads(args.threads)
    flags = cpu_flags()
    print_machine()
    print("flags    " + ", ".join(f"{name} {'yes' if flag in flags else 'no'}" for name, flag in
                                  (("AVX2", "avx2"), ("AVX-512", "avx512f"), ("AVX-512 BF16", "avx512_bf16"),
                                   ("AMX-BF16", "amx_bf16"))))
    print(f"bf16     {'on' if cpu_bf16_supported() else 'off'} for autocast=auto")
    peak = {}
    if not args.no_peak:
        peak = peak_gflops(cpu_bf16_supported())
        print("peak     " + ", ".join(f"{k} {v:.0f} GFLOP/s" for k, v in peak.items()))
    print()
    conv_peak = peak.get("conv3x3 bf16") or peak.get("conv3x3 fp32")
    recipes = args.recipe or list(DEFAULT_RECIPES)
    head = (f"{'batch':>5} {'input':>5} {'params':>8} {'data ms':>8} {'fwd+bwd ms':>10} {'step ms':>8} "
            f"{'wait':>5} {'views/s':>8} {'GFLOP/view':>10} {'GFLOP/s':>8} {'of conv peak':>12}  recipe")
    print(head)
    for recipe, compiled in [(r, c) for r in recipes for c in ((False, True) if args.compile else (False,))]:
        r = measure_recipe(recipe.split(), args.steps, compiled)
        if compiled:
            print(f"{'':>5} compiling took {r['first_s']:.1f} s (the first step)")
        share = f"{r['gflops'] / conv_peak:.0%}" if conv_peak else "n/a"
        print(f"{r['batch']:>5} {r['input']:>5} {r['params'] / 1e6:>7.2f}M {r['data_ms']:>8.0f} {r['fb_ms']:>10.0f} "
              f"{r['step_ms']:>8.0f} {r['wait']:>5.0%} {r['views_s']:>8.1f} {r['gflop_view']:>10.2f} "
              f"{r['gflops']:>8.0f} {share:>12}  {r['recipe']}" + (" (bf16)" if r["bf16"] else ""), flush=True)
    if conv_peak:
        print(f"\nthe share is of the {'bf16' if 'conv3x3 bf16' in peak else 'fp32'} convolution peak")
