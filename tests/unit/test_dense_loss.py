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
    assert set(terms) == {"quality", "angle", "width"}
    assert float(terms["quality"]) == pytest.approx(math.log(2), rel=1e-6)
    assert float(terms["angle"]) == pytest.approx(1.0, rel=1e-6)
    assert float(terms["width"]) == pytest.approx((12.0 / S) ** 2, rel=1e-6)
    assert float(loss) == pytest.approx(sum(weights[k] * float(v) for k, v in terms.items()), rel=1e-6)


def test_the_weights_are_saved_with_the_model_and_the_defaults_fill_the_rest():
    model = _model(loss_weights={"width": 0.25})
    assert model.hparams.loss_weights == {"quality": 1.0, "angle": 1.0, "width": 0.25}
    cfg = compose_cfg(["model=dense", "model.loss_weights.angle=2"])
    assert build_module(cfg).hparams.loss_weights == {"quality": 1.0, "angle": 2.0, "width": 1.0}


@pytest.mark.parametrize("weights,words", [
    ({"qualty": 1.0}, "unknown model.loss_weights key(s) qualty"),
    ({"angle": -1.0}, "model.loss_weights.angle must be a finite number >= 0"),
    ({"width": "wide"}, "model.loss_weights.width must be a number"),
    ({"quality": 0, "angle": 0, "width": 0}, "all 0"),
])
def test_a_bad_weight_is_refused_naming_the_key(weights, words):
    with pytest.raises(ConfigError, match=words.replace("(", r"\(").replace(")", r"\)")):
        _model(loss_weights=weights)
