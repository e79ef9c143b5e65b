"""The moving average of the weights (callbacks.ema): its schedule and what each stage sees, worked by hand
on a one-parameter model whose every SGD step adds exactly 1 to the parameter."""

from __future__ import annotations

import math

import lightning as L
import pytest
import torch

from src.callbacks import WeightEMA, ema_decay_at, weight_ema


@pytest.mark.parametrize("n,expected", [(0, 0.0), (1, 0.5), (3, 0.75), (9, 0.9), (10, 0.9), (50, 0.9)])
def test_the_decay_is_a_plain_mean_until_it_reaches_the_set_decay(n, expected):
    assert math.isclose(ema_decay_at(0.9, n), expected)


def test_a_zero_decay_builds_no_callback_and_a_bad_one_names_the_key():
    assert weight_ema(0.0) is None
    assert isinstance(weight_ema(0.5), WeightEMA)
    with pytest.raises(ValueError, match=r"callbacks\.ema\.decay=1\.5"):
        WeightEMA(1.5)


class Counter(L.LightningModule):
    """p starts at 0; the loss -p with SGD(lr=1) adds 1 to p at every step. Validation and test record p."""

    def __init__(self):
        super().__init__()
        self.p = torch.nn.Parameter(torch.zeros(()))
        self.seen: dict[str, list[float]] = {"val": [], "test": []}

    def training_step(self, batch, batch_idx):
        return -self.p

    def validation_step(self, batch, batch_idx):
        self.seen["val"].append(float(self.p))

    def test_step(self, batch, batch_idx):
        self.seen["test"].append(float(self.p))

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=1.0)


def _loader(n):
    return torch.utils.data.DataLoader(torch.zeros(n, 1), batch_size=1)


def _ema(values, decay):
    """The average of the successive parameter values, by its definition."""
    avg = values[0]
    for n, v in enumerate(values[1:], start=1):
        k = min(decay, n / (n + 1))
        avg = k * avg + (1 - k) * v
    return avg


def test_validation_checkpoints_test_and_the_fitted_model_use_the_average(tmp_path):
    # decay 0.75: a plain mean for the first 4 updates, then p_avg <- 0.75 p_avg + 0.25 p
    model = Counter()
    ckpt = L.pytorch.callbacks.ModelCheckpoint(dirpath=tmp_path, filename="last", save_top_k=1, monitor=None)
    trainer = L.Trainer(max_epochs=2, callbacks=[WeightEMA(0.75), ckpt], default_root_dir=tmp_path, logger=False, enable_progress_bar=False,
                        enable_model_summary=False, num_sanity_val_steps=0, limit_val_batches=1)
    trainer.fit(model, train_dataloaders=_loader(3), val_dataloaders=_loader(1))
    # after epoch 1 the parameter took the values 1, 2, 3: their mean; after epoch 2 also 4, 5, 6
    assert model.seen["val"] == pytest.approx([2.0, _ema([1, 2, 3, 4, 5, 6], 0.75)])
    by_hand = ((1 + 2 + 3 + 4) / 4) * 0.75 ** 2 + 5 * 0.25 * 0.75 + 6 * 0.25
    assert _ema([1, 2, 3, 4, 5, 6], 0.75) == pytest.approx(by_hand)
    assert float(model.p.detach()) == pytest.approx(by_hand)         # fitting leaves the average in the module
    saved = torch.load(tmp_path / "last.ckpt", weights_only=False)
    assert float(saved["state_dict"]["p"]) == pytest.approx(by_hand)
    assert float(saved["current_model_state"]["p"]) == 6.0   # the raw weights, for a resumed fit
    trainer.test(model, dataloaders=_loader(1), ckpt_path=str(tmp_path / "last.ckpt"), verbose=False)
    assert model.seen["test"] == pytest.approx([by_hand])      # not the raw 6.0 Lightning's own callback loads


def test_a_resumed_fit_goes_on_from_the_raw_weights(tmp_path):
    first = Counter()
    ckpt = L.pytorch.callbacks.ModelCheckpoint(dirpath=tmp_path, filename="last", save_top_k=1, monitor=None)
    kw = dict(default_root_dir=tmp_path, logger=False, enable_progress_bar=False, enable_model_summary=False, num_sanity_val_steps=0,
              limit_val_batches=1)
    L.Trainer(max_epochs=1, callbacks=[WeightEMA(0.75), ckpt], **kw).fit(
        first, train_dataloaders=_loader(3), val_dataloaders=_loader(1))
    resumed = Counter()
    L.Trainer(max_epochs=2, callbacks=[WeightEMA(0.75)], **kw).fit(
        resumed, train_dataloaders=_loader(3), val_dataloaders=_loader(1), ckpt_path=str(tmp_path / "last.ckpt"))
    # the raw parameter went on 3 -> 4, 5, 6 and the average on from the mean of 1, 2, 3: as one fit of 6 steps
    assert resumed.seen["val"] == pytest.approx([_ema([1, 2, 3, 4, 5, 6], 0.75)])
