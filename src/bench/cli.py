"""Benchmarks (not tests): ``python -m src.bench <command> [options]``.

Commands
--------
``speed``
    The feature cache against the online pipeline: (a) backbone throughput,
    (b) cache-build throughput and b/a, (c) head epochs/s from the cache,
    (d) the paper's full protocol with the cache, (e) the online fp32 pipeline
    projected from a few batches, (f) the speed-up e/d.
``latency``
    Batch-1 latency per backbone: preprocessing, forward and decode (median
    and p95), end-to-end FPS, fp32/bf16 x eager/compiled (:mod:`src.latency`).
``step``
    Per recipe: data, forward+backward and step times, the data wait, FLOPs per view and the
    achieved share of the machine's measured matmul / convolution peak (:mod:`src.bench.step`).
``metric``
    Time :func:`src.metrics.rectangle_success` on ``--n`` random predictions,
    each against about ``--gts`` ground-truth rectangles of its image, with
    sizes typical of a 224 x 224 network input.

Each command is one ``cmd_<name>(args)`` function registered in :func:`main`.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import lightning as L
import numpy as np
import torch
from omegaconf import open_dict

from ..build import attach_cache, build_datamodule, build_module, threads_per_job
from ..cpu import cpu_bf16_supported
from ..errors import run_or_exit
from ..latency import add_latency_parser
from ..metrics import rectangle_success
from ..paper import BATCH_SIZE as PAPER_BATCH, BATCHES_PER_EPOCH as PAPER_BATCHES, MAX_EPOCHS as PAPER_EPOCHS
from ..train import train
from .common import compose_train, positive_int, print_machine, print_table
from .families import add_families_parser
from .head import add_head_parser
from .step import add_step_parser

INPUT_SIZE = 224


def time_call(fn, repeats: int) -> list[float]:
    fn()                                   # warm-up: imports, GEOS caches
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


# --------------------------------------------------------------------------
# metric
# --------------------------------------------------------------------------

def random_metric_inputs(n: int, gts: int, seed: int = 0, size: int = INPUT_SIZE):
    """``(N, 5)`` predictions and a list of ``(M_i, 5)`` ground truths, M_i uniform in [G/2, 3G/2].

    Each image has an object centre; its ground truths and the prediction lie
    around it (as on Cornell, where the labelled grasps cluster on one object),
    so most pairs overlap and the polygon intersection does real work.
    Openings 20-70 px and jaw sizes 8-30 px in a 224 x 224 input.
    """
    rng = np.random.default_rng(seed)

    def grasps(centre, k):
        g = np.empty((k, 5))
        g[:, :2] = centre + rng.normal(0.0, 0.06 * size, (k, 2))
        g[:, 2] = rng.uniform(-np.pi / 2, np.pi / 2, k)
        g[:, 3] = rng.uniform(20, 70, k) * size / INPUT_SIZE
        g[:, 4] = rng.uniform(8, 30, k) * size / INPUT_SIZE
        return g

    centres = rng.uniform(0.3 * size, 0.7 * size, (n, 2))
    lo, hi = max(1, gts // 2), max(1, (3 * gts) // 2)
    counts = rng.integers(lo, hi + 1, n)
    preds = np.concatenate([grasps(c, 1) for c in centres])
    gt_list = [grasps(c, k) for c, k in zip(centres, counts)]
    return preds, gt_list


def cmd_metric(args: argparse.Namespace) -> None:
    preds, gt_list = random_metric_inputs(args.n, args.gts, args.seed)
    pairs = int(sum(len(g) for g in gt_list))
    ok = rectangle_success(preds, gt_list)
    times = time_call(lambda: rectangle_success(preds, gt_list), args.repeats)
    med, best = statistics.median(times), min(times)
    print(f"rectangle_success: {args.n} predictions, about {args.gts} ground truths each "
          f"(uniform in [{max(1, args.gts // 2)}, {max(1, 3 * args.gts // 2)}]), "
          f"{args.repeats} repeats, seed {args.seed}; success rate {ok.mean():.3f}")
    print()
    print_table([dict(N=args.n, G=args.gts, pairs=pairs, median_s=med, min_s=best,
                      pairs_per_s=pairs / med if med > 0 else float("inf"))],
                [("N", "d"), ("G", "d"), ("pairs", "d"), ("median_s", ".4f"), ("min_s", ".4f"),
                 ("pairs_per_s", ",.0f")])
    print()
    print_machine()


# --------------------------------------------------------------------------
# speed: the feature cache against the online pipeline
# --------------------------------------------------------------------------

class _BatchTimer:
    """Lightning callback: wall time of every training batch and epoch."""

    def __new__(cls):
        class Timer(L.Callback):
            def __init__(self):
                self.batches, self.epochs = [], []

            def on_train_batch_start(self, *a):
                self._b = time.perf_counter()

            def on_train_batch_end(self, *a):
                self.batches.append(time.perf_counter() - self._b)

            def on_train_epoch_start(self, *a):
                self._e = time.perf_counter()

            def on_train_epoch_end(self, *a):
                self.epochs.append(time.perf_counter() - self._e)

        return Timer()


def _fit_timed(cfg, model, dm, epochs: int, batches: int | None = None):
    timer = _BatchTimer()
    trainer = L.Trainer(max_epochs=epochs, limit_train_batches=batches, limit_val_batches=0,
                        num_sanity_val_steps=0, logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False, callbacks=[timer],
                        accelerator="cpu", devices=1)
    trainer.fit(model, datamodule=dm)
    return timer


def cmd_speed(args: argparse.Namespace) -> None:
    root = os.path.abspath(args.data_root)
    base = ["data=cornell", f"data.root={root}", "augmentation=rotate_zoom", "depth=blue",
            "logger=none", "callbacks.image_grid.every_n_epochs=0", f"cache.batch_size={args.batch}",
            f"cache.workers={args.workers}"]
    rows = []
    for name in args.backbones:
        pre = "true" if (args.pretrained or name == "efficientnet_lite0") else "false"
        common = base + [f"backbone={name}", f"backbone.pretrained={pre}"]
        cfg = compose_train(common)
        torch.set_num_threads(threads_per_job(cfg))
        model = build_module(cfg)
        variants = 48
        # (a) pure backbone throughput at the cache-build batch size and precision
        x = torch.randn(args.batch, 3, 224, 224)
        with torch.inference_mode():
            model.features(x[:8])
            t0 = time.perf_counter()
            for _ in range(args.backbone_batches):
                model.features(x)
            a = args.batch * args.backbone_batches / (time.perf_counter() - t0)
        # (b) cache build, from the files to the stored features, on the first --images images
        with tempfile.TemporaryDirectory(dir=os.path.dirname(root)) as tmp:
            cfg_b = compose_train(common + [f"data.max_images={args.images}", "data.val_fraction=0.1",
                                        f"cache.dir={tmp}"])
            dm = build_datamodule(cfg_b)
            dm.build_source()
            attach_cache(cfg_b, model, dm)
            t0 = time.perf_counter()
            dm.setup("fit")
            build_s = time.perf_counter() - t0
            views = sum(c.features.shape[0] * c.features.shape[1] for c in dm.caches.values())
            b = views / build_s
            # (c) head training from the cache, epochs of the paper's 100 x 128 samples
            timer = _fit_timed(cfg_b, model, dm, args.head_epochs)
            c = 1.0 / statistics.median(timer.epochs[1:] or timer.epochs)
            val_s = 0.0
        # (d) the full protocol with the cache: build every view of the set, then 25 epochs
        n_train = int(round(args.full_images * 0.9))
        n_val = args.full_images - n_train
        d_views = n_train * variants + n_val
        d = d_views / b + PAPER_EPOCHS / c + val_s
        d_kind = "projected"
        if args.full:
            with tempfile.TemporaryDirectory(dir=os.path.dirname(root)) as tmp:
                cfg_d = compose_train(common + [f"cache.dir={tmp}/cache", "trainer.enable_progress_bar=false"])
                with open_dict(cfg_d):
                    cfg_d.run_dir = f"{tmp}/run"
                t0 = time.perf_counter()
                rec = train(cfg_d)
                d, d_kind = time.perf_counter() - t0, "measured"
                print(f"{name}: full protocol val/acc {rec['metrics']['val/acc']:.3f}", flush=True)
        # (e) online, fp32, no cache: per-sample rate over a few batches, projected
        cfg_e = compose_train(common + ["cache=off", "model.backbone_autocast=off",
                                   f"data.batch_size={args.online_batch}", f"data.max_images={args.images}",
                                   f"data.num_workers={args.workers}"])
        model_e = build_module(cfg_e)
        dm_e = build_datamodule(cfg_e)
        timer = _fit_timed(cfg_e, model_e, dm_e, 1, args.online_batches)
        per_batch = statistics.median(timer.batches[1:] or timer.batches)
        e_rate = args.online_batch / per_batch
        e = PAPER_EPOCHS * PAPER_BATCHES * PAPER_BATCH / e_rate + n_val * PAPER_EPOCHS / e_rate
        rows.append(dict(backbone=name, precision="bf16" if model.autocast else "fp32", a=a, b=b,
                         ratio=b / a, c=c, d_min=d / 60, d_kind=d_kind, e_rate=e_rate, e_h=e / 3600, f=e / d))
        print(f"{name}: a {a:.1f} img/s, b {b:.1f} img/s, c {c:.2f} epochs/s, "
              f"d {d / 60:.1f} min, e {e_rate:.1f} samples/s -> {e / 3600:.1f} h projected", flush=True)
    print()
    print(f"paper protocol: {PAPER_EPOCHS} epochs x {PAPER_BATCHES} batches x {PAPER_BATCH}; "
          f"set {root} ({args.full_images} images: {int(round(args.full_images * 0.9))} train x 48 variants "
          f"+ {args.full_images - int(round(args.full_images * 0.9))} val views); cache build batch {args.batch}, "
          f"workers {args.workers}")
    print("(a) backbone img/s   (b) cache build img/s, files to stored features, and b/a   "
          "(c) head epochs/s from the cache")
    print("(d) full protocol with the cache, build included (measured with --full, else projected from b, c)   "
          "(e) online fp32 without the cache (projected from a few batches)   (f) e/d")
    print()
    print_table(rows, [("backbone", "s"), ("precision", "s"), ("a", ".1f"), ("b", ".1f"), ("ratio", ".2f"),
                       ("c", ".2f"), ("d_min", ".1f"), ("d_kind", "s"), ("e_rate", ".1f"), ("e_h", ".2f"), ("f", ".0f")])
    print()
    print_machine()
    print(f"bf16     {'on' if cpu_bf16_supported() else 'off'} (AVX-512 BF16 / AMX detected: {cpu_bf16_supported()})")


# --------------------------------------------------------------------------

def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m src.bench", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("metric", help="time rectangle_success on random grasps")
    p.add_argument("--n", type=positive_int, default=1000, help="number of predictions (images)")
    p.add_argument("--gts", type=positive_int, default=10, help="about this many ground truths per image")
    p.add_argument("--repeats", type=positive_int, default=5, help="timed repeats after one warm-up")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_metric)

    p = sub.add_parser("speed", help="feature cache vs online pipeline, per backbone (issue table a-f)")
    p.add_argument("--backbones", nargs="+", default=["alexnet", "resnet50", "vgg19_bn"])
    p.add_argument("--data-root", default="outputs/data/synthetic-0-885",
                   help="a Cornell-format set (python -m src.data.synthetic --out ... --images 885)")
    p.add_argument("--full-images", type=positive_int, default=885, help="images of the full protocol (d)")
    p.add_argument("--images", type=positive_int, default=20, help="images used to measure (b), (c), (e)")
    p.add_argument("--batch", type=positive_int, default=64, help="cache-build batch size")
    p.add_argument("--workers", type=int, default=1, help="DataLoader workers for preprocessing")
    p.add_argument("--backbone-batches", type=positive_int, default=3)
    p.add_argument("--head-epochs", type=positive_int, default=3)
    p.add_argument("--online-batch", type=positive_int, default=32)
    p.add_argument("--online-batches", type=positive_int, default=3)
    p.add_argument("--pretrained", action="store_true", help="ImageNet weights (torchvision cache)")
    p.add_argument("--full", action="store_true", help="run (d) for real instead of projecting it")
    p.set_defaults(func=cmd_speed)

    add_latency_parser(sub)
    add_families_parser(sub)
    add_step_parser(sub)
    add_head_parser(sub)

    args = parser.parse_args(argv)
    run_or_exit(args.func, args)      # a user error (an old key in --recipe, a wrong root): one error: line
    return 0

