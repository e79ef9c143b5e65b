"""src.scoring's pieces without a training: the last-epochs mean, the floor's target encoding, and when the
post-fit scoring callback runs (src.evaluate's use of the same scoring is tested in test_evaluate)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
from omegaconf import OmegaConf

from src.scoring import PostFitScoring, floor_encoding, last_epochs_mean


def test_last_epochs_mean_takes_the_last_epochs_that_have_the_key():
    history = [{"val/acc": 0.1}, {"val/acc": 0.2}, {"train/loss": 1.0}, {"val/acc": 0.4}, {"val/acc": 0.6}]
    assert last_epochs_mean(history, "val/acc", 3) == pytest.approx((0.2 + 0.4 + 0.6) / 3)
    assert last_epochs_mean(history, "val/acc", 10) == pytest.approx(1.3 / 4)
    assert math.isnan(last_epochs_mean(history, "val/loss"))


def test_the_floor_is_encoded_as_the_regressor_or_its_defaults():
    regressor = OmegaConf.create({"family": "regressor", "output_norm": False, "angle": "sincos2"})
    assert floor_encoding(regressor) == (False, "sincos2")
    dense_hparams = {"family": "dense", "quality_fraction": 0.5}     # a dense checkpoint's: neither key
    assert floor_encoding(dense_hparams) == (True, "sincos")
    assert floor_encoding(None) == (True, "sincos")


class _Untouchable:
    """A data module that fails the test if the callback reads it."""

    def __getattr__(self, name):
        raise AssertionError(f"the callback read datamodule.{name}")


def test_post_fit_scoring_leaves_other_ranks_to_rank_0():
    trainer = SimpleNamespace(interrupted=False, is_global_zero=False, datamodule=_Untouchable())
    scoring = PostFitScoring((True, "sincos"), SimpleNamespace(best_model_path="best.ckpt"))
    scoring.on_fit_end(trainer, None)
    assert scoring.floor is None and scoring.other_result == {}


def test_post_fit_scoring_gives_no_floor_for_augmented_validation():
    """With eval.augment=true the validation views are augmented: no fixed view, so no floor and no second
    protocol (the data module's views are never built: its stores hold placeholders)."""
    dm = SimpleNamespace(stores={"train": object(), "val": object()}, eval_augment=True, crop_center="image")
    trainer = SimpleNamespace(interrupted=False, is_global_zero=True, datamodule=dm)
    scoring = PostFitScoring((True, "sincos"), SimpleNamespace(best_model_path="x.ckpt"))
    scoring.on_fit_end(trainer, None)
    assert scoring.floor is None and scoring.other_result == {}
