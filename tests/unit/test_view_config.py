"""One ``view`` node (conf/view/) is given whole to the data module and to the model: they cannot disagree,
and the keys it replaced are refused naming it."""

from __future__ import annotations

import pytest

from helpers import compose_cfg
from src.build import build_datamodule, build_module, view_of
from src.errors import ConfigError
from src.record import essentials
from src.renamed import check_evaluate_overrides, check_overrides


@pytest.mark.parametrize("overrides, expect", [
    # the default data, the synthetic set, shows 400 px of its frames (conf/view/synthetic.yaml); Cornell's, 300
    ([], {"input_size": 224, "crop_size": 400, "crop_center": "image", "border": "replicate", "depth": "blue"}),
    (["data=cornell"], {"input_size": 224, "crop_size": 300, "crop_center": "image"}),
    (["experiment=paper"], {"input_size": 224, "crop_size": 400, "crop_center": "gt", "border": "replicate"}),
    (["experiment=cornell_quick", "depth=none"],
     {"input_size": 112, "crop_size": 224, "crop_center": "image", "border": "constant", "depth": "none"}),
    (["experiment=quickstart"], {"input_size": 112, "crop_size": 400, "crop_center": "image", "border": "constant"}),
    (["data=synthetic", "view.crop_size=350"], {"crop_size": 350}),
    (["data=synthetic_jacquard"], {"crop_size": 1024, "crop_center": "image"}),   # the Jacquard layout's own view
    (["data=jacquard"], {"crop_size": 1024, "crop_center": "image", "input_size": 224}),
    (["data=jacquard", "view.crop_size=600", "view.crop_center=gt"], {"crop_size": 600, "crop_center": "gt"}),
])
def test_the_data_module_and_the_model_get_the_same_view(overrides, expect):
    cfg = compose_cfg(overrides + ["backbone.pretrained=false"])
    view = view_of(cfg)
    assert {k: getattr(view, k) for k in expect} == expect
    # the data module makes every view with it, and the model saves the same (its checkpoint's `preprocessing`)
    assert build_datamodule(cfg).view == view
    assert build_module(cfg).view == view


def test_the_data_config_has_no_view_keys_left():
    cfg = compose_cfg([])
    assert not {"input_size", "crop_size", "crop_center", "border", "depth"} & set(cfg.data)


@pytest.mark.parametrize("arg, new", [
    ("data.input_size=112", "view.input_size=112"),
    ("data.crop_size=224", "view.crop_size=224"),
    ("data.crop_center=gt,image", "view.crop_center=gt,image"),
    ("data.border=constant", "view.border=constant"),
])
def test_the_view_keys_that_moved_are_refused_naming_the_view_node(arg, new):
    with pytest.raises(ConfigError) as info:
        check_overrides([arg])
    assert new in str(info.value)


def test_evaluate_refuses_view_keys_because_the_view_is_the_checkpoints():
    for arg in ("view.crop_size=224", "data.input_size=64", "view.border=constant", "view.depth=none", "view=jacquard"):
        with pytest.raises(ConfigError, match="checkpoint's view.*crop_center=gt\\|image\\|depth"):
            check_evaluate_overrides(["ckpt=x.ckpt", arg])
    check_evaluate_overrides(["ckpt=x.ckpt", "crop_center=image", "data=cornell", "data.root=/data/view.crop_size=1"])


def test_the_record_names_the_depth_placement_the_view_used():
    assert essentials(compose_cfg(["depth=none"]))["depth"] == "none"
    # view.depth set on its own (the depth group left at blue): the record follows what the model was given
    cfg = compose_cfg(["view.depth=rgbd4", "backbone.pretrained=false", "backbone=alexnet"])
    assert essentials(cfg)["depth"] == "rgbd4" == build_module(cfg).view.depth
