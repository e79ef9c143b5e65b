"""src.bench step: FLOPs per view against a hand count, the step's parts from a real recipe, and the machine line."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from helpers import tiny_dense_overrides
from src.bench.cli import main
from src.bench.step import flops_per_view, measure_recipe


class OneConv(nn.Module):
    """A 3 -> 4 channel 3x3 convolution (no bias) whose loss is the sum of its output."""

    def __init__(self):
        super().__init__()
        self.conv = nn.Conv2d(3, 4, 3, padding=1, bias=False)

    def forward(self, x):
        return self.conv(x)

    def loss(self, out, batch):
        return out.sum()


def test_flops_per_view_is_the_hand_count_of_forward_and_weight_gradient():
    # forward: 2 FLOPs (multiply, add) x 8 x 8 outputs x 4 channels x 3 x 3 x 3 taps = 13,824 per view;
    # backward: the weight gradient costs the same again (the input needs no gradient), so 27,648 a view
    batch = {"x": torch.randn(5, 3, 8, 8)}
    assert flops_per_view(OneConv(), batch) == 2 * 13_824


def test_measure_recipe_times_the_parts_of_a_real_step(synth_root):
    overrides = tiny_dense_overrides(synth_root) + ["model.net.channels=4", "model.net.stem_stride=2",
                                                    "data.batch_size=4", "data.prefetch=2"]
    r = measure_recipe(overrides, steps=1)
    assert r["batch"] == 4 and r["input"] == 64 and r["params"] > 1000
    assert r["data_ms"] > 0 and r["fb_ms"] > 0 and r["step_ms"] > 0 and r["compute_ms"] > 0
    assert r["prefetch"] == 2                     # the recipe's data.prefetch: the step is timed as trained
    # the wait is what the step takes beyond the same step on a batch already made, over the step: timings
    # under load, so only its definition is checked
    assert r["wait"] == pytest.approx(max(0.0, r["step_ms"] - r["compute_ms"]) / r["step_ms"])
    assert r["views_s"] == 4 / (r["step_ms"] / 1e3)
    # the strided stem: a quarter of the full-resolution network's FLOPs, give or take the first layer
    full = measure_recipe(overrides[:-3] + ["model.net.stem_stride=1", "data.batch_size=4"], steps=1)
    assert 0.2 < r["gflop_view"] / full["gflop_view"] < 0.3


def test_the_compiled_variant_times_the_same_recipe_with_its_network_compiled(synth_root, monkeypatch):
    # torch.compile itself takes tens of seconds here; what the option must do is wrap the network (seen
    # through a stand-in that records what it was given) and time the first step apart
    overrides = tiny_dense_overrides(synth_root) + ["model.net.channels=4", "data.batch_size=4"]
    wrapped = []
    monkeypatch.setattr(torch, "compile", lambda net: wrapped.append(net) or net)
    r = measure_recipe(overrides, steps=1, compiled=True)
    assert len(wrapped) == 1 and isinstance(wrapped[0], torch.nn.Module)
    assert r["recipe"].endswith(" (compiled)") and r["first_s"] > 0 and r["fb_ms"] > 0
    plain = measure_recipe(overrides, steps=1)
    assert len(wrapped) == 1 and not plain["recipe"].endswith("(compiled)")


def test_the_head_floor_counts_every_product_of_a_step_by_hand():
    from src.bench.head import matmul_shapes, measure_head
    from src.models.head import GraspHead

    # Linear(10, 512), Linear(512, 512), Linear(512, 6) at batch 4: each layer's forward and weight gradient,
    # and the input gradient of the second and third (the cached features need none): 3 + 3 + 2 products
    shapes = matmul_shapes(GraspHead(10), 4)
    assert shapes == [(4, 10, 512), (512, 4, 10),
                      (4, 512, 512), (512, 4, 512), (4, 512, 512),
                      (4, 512, 6), (6, 4, 512), (4, 6, 512)]
    r = measure_head(10, 4, steps=2)
    assert r["params"] == 10 * 512 + 512 + 512 * 512 + 512 + 512 * 6 + 6
    assert r["floor_ms"] > 0 and r["opt_ms"] > 0 and r["ratio"] == r["step_ms"] / r["floor_ms"]


def test_a_recipe_with_an_old_key_is_one_error_naming_the_new_key(capsys):
    """Issue #20: `bench step --recipe` composes as `python -m src.train` does, and refuses the same old keys."""
    with pytest.raises(SystemExit) as info:
        main(["step", "--no-peak", "--steps", "1", "--recipe", "experiment=quickstart backbone=unet"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "error: " in err and "model=dense model/net=unet" in err and "Traceback" not in err
