"""Configuration keys that moved, and the message a command line or config that still uses one gets.

A detector is a model family (``model=regressor|dense``), an image backbone (``backbone=``, or ``none``)
and, for the dense family, a network (``model/net=``). Before, ``backbone=`` also named the dense networks
trained from scratch, their options sat under ``backbone.*``, and the regressor's target encoding
(``angle``, ``output_norm``) was global. The view (input size, crop size and centre, border) was four
``data.*`` keys that the model copied; it is one ``view`` node now, given to both. Hydra would answer an old command line with "Key 'angle' is not
in struct" or a list of backbone files, and would silently merge an old key written in a user's own YAML;
these checks name the new key instead. Old checkpoints load as they are (each family's
``upgrade_hparams``).
"""

from __future__ import annotations

import re
from typing import Iterable

from omegaconf import DictConfig, OmegaConf

from .errors import ConfigError

#: an old key -> the key that replaces it
RENAMED_KEYS = {
    "angle": "model.angle",
    "output_norm": "model.output_norm",
    "backbone.channels": "model.net.channels",
    "backbone.dropout": "model.net.dropout",
    "backbone.stem_stride": "model.net.stem_stride",
    "model.channels": "model.net.channels",
    "model.dropout": "model.net.dropout",
    "model.stem_stride": "model.net.stem_stride",
    "data.input_size": "view.input_size",
    "data.crop_size": "view.crop_size",
    "data.crop_center": "view.crop_center",
    "data.border": "view.border",
}
#: what ``python -m src.evaluate`` says to a view key: the view is the checkpoint's
EVALUATE_VIEW_KEYS = ("data.input_size", "data.crop_size", "data.crop_center", "data.border", "view.input_size",
                      "view.crop_size", "view.crop_center", "view.border", "view.depth", "view")
#: old ``backbone=`` choices that are dense networks trained from scratch now
DENSE_NETS_WERE_BACKBONES = ("grconvnet", "ggcnn", "unet")

SWEEP_PARAMS = "hydra.sweeper.params."
_OVERRIDE = re.compile(r"^(?:\+\+|\+|~)?(?P<key>[^=~+][^=]*?)(?:@[^=]*)?(?:=(?P<value>.*))?$")


def _values(value: str) -> list[str]:
    """The choices of an override's value: ``a``, a sweep ``a,b`` or ``choice(a, b)``."""
    inner = re.sub(r"^\w+\((.*)\)$", r"\1", value.strip())
    return [v.strip().strip("'\"") for v in inner.split(",")]


def _new_choice(name: str) -> str:
    return f"model=dense model/net={name}"


def check_overrides(args: Iterable[str]) -> None:
    """Refuse command-line overrides that use an old key, naming the new one (before Hydra composes)."""
    for arg in args:
        if arg.startswith("-"):
            continue
        m = _OVERRIDE.match(arg)
        if not m:
            continue
        key, value = m.group("key").strip(), m.group("value")
        prefix = ""
        if key.startswith(SWEEP_PARAMS):        # a sweeper's search space names the keys its trials set
            prefix, key = SWEEP_PARAMS, key[len(SWEEP_PARAMS):]
        elif key.startswith("hydra."):
            continue
        if key in RENAMED_KEYS:
            new = RENAMED_KEYS[key]
            raise ConfigError(f"override {arg!r}: the key {key} is now {new}; write "
                              f"{prefix}{new}={value if value is not None else '...'}")
        if key == "backbone" and value is not None:
            old = [v for v in _values(value) if v in DENSE_NETS_WERE_BACKBONES]
            if old:
                raise ConfigError(f"override {arg!r}: {old[0]} is a dense network trained from scratch, not an image "
                                  f"backbone; write {_new_choice(old[0])} (the backbone becomes none by itself)")


def current_overrides(args: Iterable[str]) -> list[str]:
    """``args`` written with today's keys: each moved key under its new name, and ``backbone=`` naming dense
    networks as ``model=dense model/net=...`` (what an old sweep's command would be today; a report prints
    it beside the old one). A ``backbone=`` sweep that mixes image backbones with dense networks cannot be
    one override and stays as it is (it fails with the message of :func:`check_overrides`)."""
    out = []
    for arg in args:
        m = _OVERRIDE.match(arg)
        if arg.startswith("-") or not m:
            out.append(arg)
            continue
        sign = arg[:len(arg) - len(arg.lstrip("+~"))]
        key, value = m.group("key").strip(), m.group("value")
        prefix = SWEEP_PARAMS if key.startswith(SWEEP_PARAMS) else ""
        bare = key[len(prefix):]
        tail = "" if value is None else f"={value}"
        if bare in RENAMED_KEYS:
            out.append(f"{sign}{prefix}{RENAMED_KEYS[bare]}{tail}")
        elif bare == "backbone" and value is not None and not sign and \
                all(v in DENSE_NETS_WERE_BACKBONES for v in _values(value)):
            out += [f"{prefix}model=dense", f"{prefix}model/net={value}"]
        else:
            out.append(arg)
    return out


def check_evaluate_overrides(args: Iterable[str]) -> None:
    """``python -m src.evaluate`` makes the checkpoint's view; a view key on its command line would be ignored,
    so it is refused, naming what does change the evaluation's view (its crop centre)."""
    for arg in args:
        m = _OVERRIDE.match(arg)
        if m and m.group("key").strip() in EVALUATE_VIEW_KEYS:
            raise ConfigError(f"override {arg!r}: evaluate makes the checkpoint's view (input size, crop size, "
                              f"border: what the model was trained on); crop_center=gt|image|depth changes its "
                              f"crop centre")


def check_config(cfg: DictConfig) -> None:
    """Refuse a composed config that carries an old key (a user's own YAML merges one in silently)."""
    for old, new in RENAMED_KEYS.items():
        if OmegaConf.select(cfg, old, default=None, throw_on_missing=False) is not None:
            raise ConfigError(f"the config sets {old}, which is now {new}; move it there (in the YAML that sets it, "
                              f"or on the command line as {new}=...)")
