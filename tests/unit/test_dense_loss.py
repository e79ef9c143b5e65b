"""The dense family's loss and its weights (model.loss_weights), by hand: with every raw map 0 the BCE of each
pixel is ln 2, the angle loss on a grasp pixel is cos²2θ + sin²2θ = 1, and the width loss is (w / S)²."""

from __future__ import annotations

import math

import pytest
import torch

from helpers import compose_cfg
from src.build import build_module
from src.errors import ConfigError
from src.models.dense import DenseGraspModule

VIEW = {"input_size": 32, "crop_size": 32, "crop_center": "image", "depth": "blue"}
S = 32


def _model(**kw):
    return DenseGraspModule(net={"name": "ggcnn"}, preprocessing=VIEW, backbone_autocast="off", **kw)


def _one_grasp(w=12.0):
    # one horizontal rectangle at the view's centre, w wide and 6 high; a second row of NaN is padding
    return torch.tensor([[[16.0, 16.0, 0.3, w, 6.0], [math.nan] * 5]])


@pytest.mark.parametrize("weights", [None, {"quality": 2.0, "angle": 0.5, "width": 3.0}, {"angle": 0.0}])
def test_the_loss_is_the_weighted_sum_of_its_three_parts(weights):
    model = _model(loss_weights=weights)
    w = {"quality": 1.0, "angle": 1.0, "width": 1.0, **(weights or {})}
    loss = model.per_sample_loss(torch.zeros(1, 4, S, S), _one_grasp(12.0))
    by_hand = w["quality"] * math.log(2) + w["angle"] * 1.0 + w["width"] * (12.0 / S) ** 2
    assert loss.shape == (1,) and float(loss) == pytest.approx(by_hand, rel=1e-6)


def test_the_logged_terms_are_the_unweighted_parts_and_weight_to_the_loss():
    weights = {"quality": 2.0, "angle": 0.5, "width": 3.0}
    loss, terms = _model(loss_weights=weights).eval_loss_and_terms(torch.zeros(1, 4, S, S), {"gts": _one_grasp(12.0)})
    # rank (weight 0 by default) is neither computed nor logged
    assert set(terms) == {"quality", "angle", "width"}
    assert float(terms["quality"]) == pytest.approx(math.log(2), rel=1e-6)
    assert float(terms["angle"]) == pytest.approx(1.0, rel=1e-6)
    assert float(terms["width"]) == pytest.approx((12.0 / S) ** 2, rel=1e-6)
    assert float(loss) == pytest.approx(sum(weights.get(k, 0.0) * float(v) for k, v in terms.items()), rel=1e-6)


def test_the_weights_are_saved_with_the_model_and_the_defaults_fill_the_rest():
    model = _model(loss_weights={"width": 0.25})
    assert model.hparams.loss_weights == {"quality": 1.0, "angle": 1.0, "width": 0.25, "rank": 0.0}
    cfg = compose_cfg(["model=dense", "model.loss_weights.angle=2"])
    assert build_module(cfg).hparams.loss_weights == {"quality": 1.0, "angle": 2.0, "width": 1.0, "rank": 0.0}


@pytest.mark.parametrize("weights,words", [
    ({"qualty": 1.0}, "unknown model.loss_weights key(s) qualty"),
    ({"angle": -1.0}, "model.loss_weights.angle must be a finite number >= 0"),
    ({"width": "wide"}, "model.loss_weights.width must be a number"),
    ({"quality": 0, "angle": 0, "width": 0}, "all 0"),
    ({"rank": -1.0}, "model.loss_weights.rank must be a finite number >= 0"),
])
def test_a_bad_weight_is_refused_naming_the_key(weights, words):
    with pytest.raises(ConfigError, match=words.replace("(", r"\(").replace(")", r"\)")):
        _model(loss_weights=weights)


def test_a_gaussian_quality_target_enters_the_loss_with_its_mass():
    """model.quality_shape=gaussian: with every quality logit x, each pixel's BCE is softplus(x) - x q, so the
    view's quality loss is softplus(x) - x mean(q); a Gaussian of std 3 and 3 px (w 12, half the opening; h 6)
    cut at 3 std holds 2 pi 3 3 (1 - exp(-4.5)) of quality (the integral; the pixel sum agrees to 1 %)."""
    x = 2.0
    raw = torch.zeros(1, 4, S, S)
    raw[:, 0] = x
    _, terms = _model(quality_fraction=0.5, quality_shape="gaussian").eval_loss_and_terms(raw, {"gts": _one_grasp(12.0)})
    mass = 2 * math.pi * 3 * 3 * (1 - math.exp(-4.5))
    assert float(terms["quality"]) == pytest.approx(math.log1p(math.exp(x)) - x * mass / S ** 2, rel=1e-2)
    # the angle and width terms are quality-weighted means over the grasp pixels: one rectangle, so exactly
    # cos² + sin² = 1 and (w / S)² as with the box
    assert float(terms["angle"]) == pytest.approx(1.0, rel=1e-6)
    assert float(terms["width"]) == pytest.approx((12.0 / S) ** 2, rel=1e-6)
    _, box = _model(quality_fraction=0.5).eval_loss_and_terms(raw, {"gts": _one_grasp(12.0)})
    assert float(box["quality"]) > float(terms["quality"]) + 0.01        # the 6 x 6 box holds less quality


def test_an_unknown_quality_shape_is_refused_naming_the_key():
    with pytest.raises(ConfigError, match="model.quality_shape 'disc'"):
        _model(quality_shape="disc")


def test_the_quality_union_scales_the_quality_target_and_leaves_the_angle_and_width_weights():
    """model.quality_union=p: one label's Gaussian enters the BCE times p (the loss softplus(x) - x p mean(q));
    the masked angle and width losses keep the labels' maximum as their weight, so with a label given twice beside
    one given once (the union weighs the pair up) their terms equal those of the plain maximum."""
    x = 2.0
    raw = torch.zeros(1, 4, S, S)
    raw[:, 0] = x
    _, one = _model(quality_fraction=0.5, quality_shape="gaussian",
                    quality_union=0.5).eval_loss_and_terms(raw, {"gts": _one_grasp(12.0)})
    mass = 2 * math.pi * 3 * 3 * (1 - math.exp(-4.5))
    assert float(one["quality"]) == pytest.approx(math.log1p(math.exp(x)) - x * 0.5 * mass / S ** 2, rel=1e-2)
    pair = [16.0, 10.0, 0.3, 12.0, 6.0]
    gts = torch.tensor([[pair, pair, [8.0, 24.0, 1.2, 6.0, 4.0]]])
    raw[:, 1:] = torch.linspace(-1, 1, S * S).reshape(1, S, S)
    _, plain = _model(quality_fraction=0.5, quality_shape="gaussian").eval_loss_and_terms(raw, {"gts": gts})
    _, union = _model(quality_fraction=0.5, quality_shape="gaussian",
                      quality_union=0.5).eval_loss_and_terms(raw, {"gts": gts})
    assert float(union["angle"]) == pytest.approx(float(plain["angle"]), rel=1e-6)
    assert float(union["width"]) == pytest.approx(float(plain["width"]), rel=1e-6)
    assert float(union["quality"]) != pytest.approx(float(plain["quality"]), rel=1e-3)


@pytest.mark.parametrize("p", [-0.1, 1.5])
def test_a_quality_union_out_of_range_is_refused_naming_the_key(p):
    with pytest.raises(ConfigError, match=r"model.quality_union must be in \[0, 1\]"):
        _model(quality_union=p)


def test_the_rank_loss_is_the_kl_divergence_of_the_pixel_distributions_by_hand():
    """model.loss_weights.rank: the quality logits as a softmax over the view's pixels against the target quality
    normalised. With every logit 0 the softmax is uniform, 1 / S², and a box target of n equal pixels is 1 / n
    on each, so the KL divergence is ln(S² / n); with logit a on the target's pixels, 0 elsewhere, it is
    ln((n e^a + S² - n) / n) - a. A view without labels adds 0."""
    from src.maps import rasterise
    from src.models.dense import rank_loss

    gts = _one_grasp(12.0)
    q = rasterise(gts, S, 1 / 3)["quality"]
    n = float(q.sum())
    assert n > 10
    assert float(rank_loss(torch.zeros(1, S, S), q)) == pytest.approx(math.log(S * S / n), rel=1e-5)
    a = 3.0
    z = a * q
    by_hand = math.log((n * math.exp(a) + S * S - n) / n) - a
    assert float(rank_loss(z, q)) == pytest.approx(by_hand, rel=1e-5)
    assert float(rank_loss(torch.randn(1, S, S), torch.zeros(1, S, S))) == 0.0
    # in the loss: weight r adds r times it, and the logged term is the same value
    raw = torch.zeros(1, 4, S, S)
    raw[:, 0] = z
    base = _model().per_sample_loss(raw, gts)
    loss, terms = _model(loss_weights={"rank": 0.5}).eval_loss_and_terms(raw, {"gts": gts})
    assert float(terms["rank"]) == pytest.approx(by_hand, rel=1e-5)
    assert "rank" in _model(loss_weights={"rank": 0.5}).loss_term_names and "rank" not in _model().loss_term_names
    assert float(loss) == pytest.approx(float(base) + 0.5 * by_hand, rel=1e-5)
    # and only the rank term when the others weigh 0 (the check for all-0 weights counts it)
    only = _model(loss_weights={"quality": 0.0, "angle": 0.0, "width": 0.0, "rank": 1.0}).per_sample_loss(raw, gts)
    assert float(only) == pytest.approx(by_hand, rel=1e-5)
