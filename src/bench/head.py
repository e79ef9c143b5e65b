"""The paper's head trained from cached features, against its own matmul floor: ``python -m src.bench head``.

With the feature cache (``cache=on``) a training step of the regressor is the head alone: Linear(F, 512),
Tanh, Dropout, Linear(512, 512), Tanh, Dropout, Linear(512, 6) on a batch of cached features, in fp32 (the
cached path runs the head outside autocast), an MSE loss, the backward and the project's optimiser (fused
Adam). For each feature size (AlexNet's 9,216, VGG19-BN's 25,088 by default) this prints, in ms:

* **floor**: every matrix product of one step, timed alone as plain ``mm`` calls: each layer's forward,
  its weight gradient, and the input gradient of every layer but the first (the cached features need
  none); what the step cannot go below on this CPU;
* **step**: the whole step in plain torch (forward, loss, backward, ``zero_grad``, optimiser);
* **optimizer**: the fused Adam update alone, on the head's parameters (it reads and writes four
  float32 values a weight, so it is bound by memory, not by arithmetic);
* **step / floor**: issue #18 asks for at most 2.

Lightning's own loop and the cache's batch assembly come on top (``python -m src.bench speed``, column
c, measures whole epochs).
"""

from __future__ import annotations

import argparse

import torch
import torch.nn.functional as F

from ..models.head import GraspHead
from .common import median_time, positive_int, print_machine, print_table


def add_head_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("head", help="the paper's head from cached features: a step against its "
                                           "matmul floor", description=__doc__.split("\n\n")[0])
    p.add_argument("--features", type=positive_int, nargs="+", default=[9216, 25088],
                   help="feature sizes (AlexNet 9216, VGG19-BN 25088, ResNet50 2048)")
    p.add_argument("--batch", type=positive_int, default=128, help="the paper's batch size")
    p.add_argument("--steps", type=positive_int, default=20, help="timed steps (after 3 warm-up)")
    p.add_argument("--threads", type=positive_int, default=None, help="torch threads (default: all cores)")
    p.set_defaults(func=cmd_head)
    return p


def matmul_shapes(head, batch: int) -> list[tuple[int, int, int]]:
    """``(m, k, n)`` of every product of one training step of ``head``'s linear layers, in order: forward
    ``(B, in) @ (in, out)``, weight gradient ``(out, B) @ (B, in)``, and input gradient ``(B, out) @
    (out, in)`` for every layer but the first."""
    layers = [m for m in head.modules() if isinstance(m, torch.nn.Linear)]
    shapes = []
    for i, lin in enumerate(layers):
        fin, fout = lin.in_features, lin.out_features
        shapes.append((batch, fin, fout))
        shapes.append((fout, batch, fin))
        if i > 0:
            shapes.append((batch, fout, fin))
    return shapes


def measure_head(features: int, batch: int, steps: int) -> dict:
    torch.manual_seed(0)
    head = GraspHead(features).train()
    opt = torch.optim.Adam(head.parameters(), lr=5e-4, fused=True)
    x = torch.randn(batch, features).half()          # the cache stores float16
    y = torch.rand(batch, 6)

    def step():
        loss = F.mse_loss(head(x.float()), y)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    step_ms = median_time(step, steps, warmup=3) * 1e3
    mats = [(torch.randn(m, k), torch.randn(k, n)) for m, k, n in matmul_shapes(head, batch)]
    floor_ms = median_time(lambda: [a @ b for a, b in mats], steps, warmup=3) * 1e3
    opt_ms = median_time(opt.step, steps, warmup=3) * 1e3
    return {"features": features, "batch": batch, "params": sum(p.numel() for p in head.parameters()),
            "floor_ms": floor_ms, "step_ms": step_ms, "opt_ms": opt_ms, "ratio": step_ms / floor_ms}


def cmd_head(args: argparse.Namespace) -> None:
    if args.threads:
        torch.set_num_threads(args.threads)
    print_machine()
    print(f"the paper's head (512-512-6, Tanh, dropout 0.5) in fp32, batch {args.batch}, fused Adam; "
          f"medians of {args.steps} steps\n")
    rows = [measure_head(f, args.batch, args.steps) for f in args.features]
    print_table(rows, [("features", "d"), ("params", ",d"), ("floor_ms", ".1f"), ("step_ms", ".1f"),
                       ("opt_ms", ".1f"), ("ratio", ".2f")])
