"""The dense family: chosen by configuration alone, learns a handful of images, and goes through the same
training, evaluation, prediction and export as the regressor."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
import torch

from helpers import CONF_DIR, compose_cfg, tiny_dense_overrides

DENSE = ["depth=only1", "view.input_size=48", "augmentation=rotate",
         "data.batch_size=8", "data.batches_per_epoch=3", "trainer.max_epochs=2", "optimizer.lr=3e-3"]


def test_family_is_chosen_by_configuration_alone():
    from src.models.dense import DenseGraspModule
    from src.models.module import GraspModule
    from src.build import build_module

    regressor = build_module(compose_cfg(["backbone=alexnet", "backbone.pretrained=false"]))
    dense = build_module(compose_cfg(["model=dense", "model/net=grconvnet", "depth=rgbd4"]))
    assert type(regressor) is GraspModule and regressor.family == "regressor"
    assert type(dense) is DenseGraspModule and dense.family == "dense"
    # GR-ConvNet's shape: a 9x9 input convolution over RGB-D, about 1.9M parameters at width 32
    first = next(m for m in dense.net.modules() if isinstance(m, torch.nn.Conv2d))
    assert first.kernel_size == (9, 9) and first.in_channels == 4
    assert 1.8e6 < dense.parameter_counts()["parameters"] < 2.0e6
    x = torch.zeros(2, 4, 64, 64)
    assert dense(x).shape == (2, 4, 64, 64)
    grasps, scores = dense.decode(dense(x))
    assert grasps.shape == (2, 5, 5) and scores.shape == (2, 5)
    ggcnn = build_module(compose_cfg(["model=dense", "model/net=ggcnn", "depth=only1"]))
    assert 5e4 < ggcnn.parameter_counts()["parameters"] < 8e4 and ggcnn.view.in_channels == 1


def test_a_small_grconvnet_overfits_a_handful_of_images(tiny_dm):
    """Four views, 100 steps: the loss falls to under a tenth and at least three of the four are decoded
    as a correct grasp (measured: 3.10 -> 0.045, 3 of 4, in about 20 s on two busy cores)."""
    from src.data.sampling import EvalViews
    from src.data.view import View
    from src.metrics import topk_success
    from src.models.dense import DenseGraspModule

    view = View(64, 300, "gt", "rgbd4")
    ds = EvalViews(tiny_dm.stores["train"], view, [(i, 0.0, 1.0) for i in range(4)], tiny_dm.max_gts)
    batch = {k: torch.stack([ds[j][k] for j in range(4)]) for k in ("x", "gts")}
    torch.manual_seed(0)
    model = DenseGraspModule(net={"name": "grconvnet", "channels": 8}, preprocessing=view.to_dict(), backbone_autocast="off")
    opt = torch.optim.Adam(model.parameters(), 3e-3)
    model.train()
    losses = []
    for _ in range(100):
        loss = model.loss(model(batch["x"]), batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.1 * losses[0], losses[::10]
    model.eval()
    grasps, _ = model.detect(batch["x"])
    assert topk_success(grasps, batch["gts"], 1).sum() >= 3


@pytest.fixture(scope="module")
def dense_run(synth_root, tmp_path_factory):
    from src.train import train

    run = tmp_path_factory.mktemp("dense_run")
    record = train(compose_cfg(tiny_dense_overrides(synth_root, "ggcnn") + DENSE, run_dir=run))
    return run, record


def test_dense_training_records_and_checkpoints(dense_run):
    run, record = dense_run
    assert record["status"] == "completed" and record["model"]["family"] == "dense"
    m = record["metrics"]
    for key in ("val/acc", "val/acc_top5", "val/loss", "train/loss", "val/acc_constant", "val_labelfree/acc",
                "val_labelfree/acc_top5", "val_labelfree/acc_constant"):
        assert math.isfinite(m[key]), key
    assert m["val/acc_top5"] >= m["val/acc"]
    # each epoch's loss terms: the dense loss is their sum (loss_weights 1 each)
    for row in record["history"]:
        for part in ("train", "val"):
            terms = [row[f"{part}/loss_{t}"] for t in ("quality", "angle", "width")]
            assert sum(terms) == pytest.approx(row[f"{part}/loss"], rel=1e-4), (part, row)
    assert record["config"]["family"] == "dense" and (record["config"]["backbone"], record["config"]["net"]) == ("none", "ggcnn")
    assert record["latency_ms"]["batch1_forward_median"] > 0 and record["model"]["parameters"] > 5e4
    ck = torch.load(run / "checkpoints" / "best.ckpt", map_location="cpu", weights_only=True)
    assert ck["hyper_parameters"]["family"] == "dense" and any(k.startswith("net.") for k in ck["state_dict"])
    # jaw_rule=data: the median jaw / opening ratio of the training labels (a ratio: any view scale or turn
    # keeps it), computed here from the label files of the 28 training images
    from src.data.registry import build_source
    from src.grasp import corners_to_grasps
    src = build_source("cornell", record["data"]["root"])
    g = np.concatenate([corners_to_grasps(src.positives(i)) for i in range(record["data"]["images"]["train"])])
    assert float(ck["state_dict"]["jaw_ratio"]) == pytest.approx(float(np.median(g[:, 4] / g[:, 3])), rel=1e-3)


def test_dense_checkpoint_through_evaluate_predict_and_export(dense_run, synth_root, tmp_path, capsys):
    from hydra import compose, initialize_config_dir

    from src.data.synthetic import render
    from src.evaluate import evaluate
    from src.export import build_export, python_reference
    from src.grasp import angle_difference
    from src.inference import load_model
    from src.predict import _main as predict_main

    run, record = dense_run
    ckpt = run / "checkpoints" / "best.ckpt"
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="evaluate", overrides=[f"ckpt={ckpt}", "data=cornell", f"data.root={synth_root}",
                                                          f"out={tmp_path / 'eval'}"])
    m = evaluate(cfg)
    assert m["family"] == "dense" and m["rectangles_per_image"] == 5
    best = next(r for r in record["history"] if r["epoch"] == record["best_epoch"])
    assert m["accuracy"] == pytest.approx(best["val/acc"])
    assert m["accuracy_top_k"]["5"] >= m["accuracy"]
    # the failures a lower peak gets right are exactly top-5's gain over top-1
    n = m["n_images"]
    assert m["failures"]["recovered_by_top_k"] == {"5": round(m["accuracy_top_k"]["5"] * n) - m["n_correct"]}
    assert sum(m["failures"]["kinds"].values()) == m["failures"]["n"] == n - m["n_correct"]
    # near ties: counted from the CSV's two qualities over the failures; this recipe ranks by the smoothed map, whose
    # global maximum is always the top peak, so no ground-truth centre is rated above it
    import csv
    assert m["decode"]["rank"] == "smoothed"
    rows = list(csv.DictReader(open(tmp_path / "eval" / "predictions.csv")))
    top, lab = (np.array([float(r[c]) for r in rows]) for c in ("top_quality", "label_quality"))
    assert np.all(lab <= top + 1e-6) and np.all((lab >= 0) & (top <= 1))
    failed = np.array([r["success"] == "0" for r in rows])
    ties = m["failures"]["near_ties"]
    assert ties["n"] == int((np.abs(top - lab)[failed] < ties["margin"]).sum()) and ties["label_rated_higher"] == 0
    if failed.any():                         # (the CSV's qualities are rounded to 5 decimals)
        assert ties["median_gap"] == pytest.approx(float(np.median((top - lab)[failed])), abs=2e-5)
    # the model's label_quality on raw maps made by hand: a quality logit of 2 at pixel (row 9, col 20), 0 elsewhere,
    # and ground truths at that pixel's centre (x 20, y 9) and outside the view. rank=raw reads sigmoid(2) there,
    # rank=smoothed the same map smoothed by decode.sigma at that pixel (src.maps.smooth); swapped x and y would
    # read 0.5, the background
    from src.maps import smooth
    dm_model = load_model(ckpt)
    assert dm_model.hparams.quality_loss == "bce"          # quality = sigmoid(logit)
    s = dm_model.view.input_size
    raw = torch.zeros(1, 4, s, s)
    raw[0, 0, 9, 20] = 2.0
    gts = torch.tensor([[[20.0, 9.0, 0.0, 10.0, 5.0], [-50.0, 9.0, 0.0, 10.0, 5.0]]])
    q = torch.sigmoid(raw[:, 0])
    dm_model.set_decode(rank="raw")
    assert dm_model.label_quality(raw, gts).item() == pytest.approx(1 / (1 + math.exp(-2.0)), abs=1e-6)
    dm_model.set_decode(rank="smoothed")
    sigma = float(dm_model.hparams.decode["sigma"])
    assert dm_model.label_quality(raw, gts).item() == pytest.approx(float(smooth(q, sigma)[0, 9, 20]), abs=1e-6)
    # label_quality=False (the post-fit scoring, which reports no near ties) skips that read and nothing else: the
    # same rectangles and scores, and the read, where made, is the CSV's label_quality column (the validation order)
    from src.build import build_datamodule
    from src.inference import Detector, detect_dataset
    det = Detector.from_checkpoint(str(ckpt))
    dm = build_datamodule(compose_cfg(tiny_dense_overrides(synth_root, "ggcnn") + DENSE))
    dm.setup("fit")
    ds = dm.eval_dataset("val", det.view)
    read, skipped = detect_dataset(det, ds, 8), detect_dataset(det, ds, 8, label_quality=False)
    assert skipped.label_quality is None and len(read.label_quality) == len(rows) == n
    np.testing.assert_array_equal(read.grasps, skipped.grasps)
    np.testing.assert_array_equal(read.scores, skipped.scores)
    np.testing.assert_allclose(read.label_quality, lab, atol=1e-5)
    # ensemble=: the same checkpoint twice averages to its own maps exactly (the same predictions); another
    # checkpoint is named in the record; a missing member or a regressor is refused, naming it
    for name, members in (("ens_same", f"{ckpt}"), ("ens_last", f"[{run / 'checkpoints' / 'last.ckpt'}]")):
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            cfg = compose(config_name="evaluate", overrides=[f"ckpt={ckpt}", "data=cornell", f"data.root={synth_root}",
                                                              f"out={tmp_path / name}", f"ensemble={members}"])
        me = evaluate(cfg)
        assert me["ensemble"] == [members.strip("[]")] and m["ensemble"] == []     # one path, or a list of them
        if name == "ens_same":
            assert me["accuracy"] == m["accuracy"] and me["accuracy_top_k"] == m["accuracy_top_k"]
            assert (tmp_path / name / "predictions.csv").read_text() == (tmp_path / "eval" / "predictions.csv").read_text()
    from types import SimpleNamespace
    from src.evaluate import EvaluateError, average_networks
    from src.inference import Detector
    det = Detector.from_checkpoint(ckpt)
    with pytest.raises(EvaluateError, match="ensemble: checkpoint .*nope.ckpt does not exist"):
        average_networks(det, ckpt, [tmp_path / "nope.ckpt"])
    with pytest.raises(EvaluateError, match="is a regressor checkpoint"):
        average_networks(SimpleNamespace(model=SimpleNamespace(family="regressor")), ckpt, [ckpt])
    # the decoding, changed for one evaluation: a fixed jaw of 5 px in every rectangle
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="evaluate", overrides=[f"ckpt={ckpt}", "data=cornell", f"data.root={synth_root}",
                                                          f"out={tmp_path / 'eval5'}", "decode.jaw_rule=fixed",
                                                          "decode.jaw_value=5"])
    m5 = evaluate(cfg)
    assert m5["decode"]["jaw_rule"] == "fixed"
    rows = list(csv.DictReader(open(tmp_path / "eval5" / "predictions.csv")))
    assert rows and all(float(r["view_h"]) == pytest.approx(5.0, abs=1e-3) for r in rows)

    sc = render(107, 0)
    import cv2
    cv2.imwrite(str(tmp_path / "s.png"), cv2.cvtColor(sc.rgb, cv2.COLOR_RGB2BGR))
    np.save(tmp_path / "s.npy", sc.depth.astype(np.float32))
    with initialize_config_dir(config_dir=str(CONF_DIR / "predict"), version_base="1.3"):
        pcfg = compose(config_name="predict", overrides=[f"ckpt={ckpt}", f"rgb={tmp_path / 's.png'}",
                                                          f"depth={tmp_path / 's.npy'}", f"out={tmp_path / 'p'}"])
    predict_main(pcfg)
    rec = json.loads((tmp_path / "p" / "s_grasp.json").read_text())
    assert len(rec["grasps"]) == 5
    scores = [g["score"] for g in rec["grasps"]]
    assert scores == sorted(scores, reverse=True)

    model = load_model(ckpt)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        exported = torch.jit.script(build_export(model))
    rgb, depth = sc.rgb, sc.depth.astype(np.float32)
    with torch.no_grad():
        grasps, got_scores = exported(torch.from_numpy(rgb), torch.from_numpy(depth), torch.tensor([320.0, 240.0]))
    _, ref = python_reference(model, rgb, depth, (320.0, 240.0))
    g, r = grasps[0].double().numpy(), ref[0]
    assert math.hypot(*(g[:2] - r[:2])) <= 1.0 and math.degrees(angle_difference(g[2], r[2])) <= 1.0
    assert abs(g[3] - r[3]) <= 1.0
    assert grasps.shape == (5, 5) and got_scores.shape == (5,)


def test_members_train_as_one_checkpoint_and_export_as_one_detector(dense_run, synth_root, tmp_path):
    """model.net.members=2 (the full tier's side-by-side training): one run, one checkpoint holding both
    networks (twice the one-network run's parameters); loaded, its maps are the mean of the two members'
    own, and its TorchScript export picks the grasp the Python pipeline does."""
    from src.data.synthetic import render
    from src.export import build_export, python_reference
    from src.inference import load_model
    from src.models.dense_nets import AveragedNets
    from src.train import train

    _, one = dense_run
    record = train(compose_cfg(tiny_dense_overrides(synth_root, "ggcnn") + DENSE
                               + ["model.net.members=2", "trainer.max_epochs=1"], run_dir=tmp_path / "run"))
    assert record["status"] == "completed" and record["config"]["net"] == "ggcnn"
    assert record["model"]["parameters"] == 2 * one["model"]["parameters"]
    assert all(math.isfinite(record["metrics"][k]) for k in ("train/loss", "val/loss", "val/acc"))
    model = load_model(tmp_path / "run" / "checkpoints" / "last.ckpt")
    assert isinstance(model.net, AveragedNets) and len(model.net.nets) == 2
    x = torch.randn(2, 1, 48, 48)
    with torch.no_grad():
        torch.testing.assert_close(model.net(x), (model.net.nets[0](x) + model.net.nets[1](x)) / 2)
    sc = render(107, 0)
    rgb, depth = sc.rgb, sc.depth.astype(np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        exported = torch.jit.script(build_export(model))
    with torch.no_grad():
        grasps, _ = exported(torch.from_numpy(rgb), torch.from_numpy(depth), torch.tensor([320.0, 240.0]))
    _, ref = python_reference(model, rgb, depth, (320.0, 240.0))
    assert math.hypot(*(grasps[0].double().numpy()[:2] - ref[0][:2])) <= 1.0
    # evaluate's ensemble= counts the checkpoint as its two networks: with a one-network run, three equal parts
    from src.evaluate import average_networks
    from src.inference import Detector
    ckpt = tmp_path / "run" / "checkpoints" / "last.ckpt"
    det = Detector.from_checkpoint(ckpt)
    single = load_model(dense_run[0] / "checkpoints" / "last.ckpt").net.eval()
    average_networks(det, ckpt, [dense_run[0] / "checkpoints" / "last.ckpt"])
    nets = det.model.net.nets
    assert len(nets) == 3 and not any(isinstance(n, AveragedNets) for n in nets)
    with torch.no_grad():
        torch.testing.assert_close(det.model.net(x), (model.net.nets[0](x) + model.net.nets[1](x) + single(x)) / 3)
    # member=k: one network of the checkpoint, decoded alone; a one-network checkpoint or a k out of range is refused
    from hydra import compose, initialize_config_dir
    from src.evaluate import EvaluateError, evaluate, keep_member
    alone = Detector.from_checkpoint(ckpt)
    keep_member(alone, ckpt, 1)
    assert not isinstance(alone.model.net, AveragedNets)
    with torch.no_grad():
        torch.testing.assert_close(alone.model.net(x), model.net.nets[1](x))
    for bad in (2, -1, True):
        with pytest.raises(EvaluateError, match="holds 2 networks"):
            keep_member(Detector.from_checkpoint(ckpt), ckpt, bad)
    with pytest.raises(EvaluateError, match="holds one network"):
        keep_member(Detector.from_checkpoint(dense_run[0] / "checkpoints" / "last.ckpt"), ckpt, 0)
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="evaluate", overrides=[f"ckpt={ckpt}", "data=cornell", f"data.root={synth_root}",
                                                          f"out={tmp_path / 'm0'}", "member=0"])
    assert evaluate(cfg)["member"] == 0


def test_image_grid_shows_the_quality_map_beside_each_view():
    """grasp_grid: ground truth green, the best rectangle bold red, the others light red, and a dense
    model's quality map (viridis) beside its view."""
    from src.callbacks import grasp_grid
    from src.grasp import GT_COLOUR, OTHER_COLOUR, PRED_COLOUR, draw_heatmap

    rgb = np.zeros((2, 32, 32, 3), np.uint8)
    gts = torch.tensor([[[16.0, 16.0, 0.0, 20.0, 8.0]], [[10.0, 10.0, 0.0, 8.0, 4.0]]])
    preds = torch.tensor([[[16.0, 16.0, math.pi / 2, 12.0, 6.0], [8.0, 8.0, 0.0, 6.0, 4.0]]] * 2)
    maps = torch.zeros(2, 32, 32)
    maps[0, 16, 16] = 1.0
    grid = grasp_grid(rgb, gts, preds, columns=2, maps=maps)
    assert grid.shape == (32, 2 * 64, 3)                       # each tile: view | quality map
    view, heat = grid[:, :32], grid[:, 32:64]
    px = view.reshape(-1, 3).astype(int)
    assert ((px[:, 1] > 150) & (px[:, 0] < 60)).any()                         # ground truth: green
    assert ((px[:, 0] > 200) & (px[:, 1] < 60)).any()                         # the best: red
    assert ((px[:, 0] > 200) & (px[:, 1] > 100) & (px[:, 2] > 100)).any()     # the others: light red
    assert GT_COLOUR[1] > 150 and PRED_COLOUR[0] > 200 and OTHER_COLOUR[1] > 100
    np.testing.assert_array_equal(heat, draw_heatmap(maps[0].numpy(), 32))
    assert tuple(heat[16, 16]) != tuple(heat[0, 0])            # the peak stands out
    assert grasp_grid(rgb, gts, preds[:, 0], columns=2).shape == (32, 64, 3)   # no maps: views only


@pytest.mark.parametrize("encoder", ["resnet18", "efficientnet_lite0", "alexnet"])
def test_decoder_over_an_image_backbones_multiscale_features(encoder):
    """A U-Net decoder over an image backbone's encoder: the maps come back at the input size; frozen, the
    encoder has no trainable parameter and stays in eval mode; fine-tuned, it gets lr x backbone_lr_mult."""
    pytest.importorskip("efficientnet_lite_pytorch") if encoder == "efficientnet_lite0" else None
    from src.models.dense import DenseGraspModule
    from src.models.dense_nets import EncoderUNet, stage_outputs

    view = {"input_size": 64, "crop_size": 300, "crop_center": "image", "depth": "rgbd4"}
    frozen = DenseGraspModule(net="encoder_unet", backbone=encoder, pretrained=False, freeze=True, preprocessing=view).train()
    assert isinstance(frozen.net, EncoderUNet) and not frozen.net.encoder.training
    assert not any(p.requires_grad for p in frozen.net.encoder.parameters())
    x = torch.randn(2, 4, 64, 64)
    assert frozen(x).shape == (2, 4, 64, 64)
    strides = [64 // f.shape[-1] for f in stage_outputs(frozen.net.encoder, x)]
    assert strides[:3] == [2, 4, 8] or encoder == "alexnet"      # AlexNet's first conv has stride 4
    assert len(frozen.param_groups()) == 1
    tuned = DenseGraspModule(net="encoder_unet", backbone=encoder, pretrained=False, freeze=False, preprocessing=view,
                             backbone_lr_mult=0.1, optimizer={"_target_": "torch.optim.Adam", "_partial_": True,
                                                              "lr": 1e-3})
    groups = tuned.configure_optimizers().param_groups
    assert len(groups) == 2 and groups[1]["lr"] == pytest.approx(1e-4)
    assert sum(p.numel() for p in groups[1]["params"]) == sum(p.numel() for p in tuned.net.encoder.parameters())


def test_latency_variants_time_every_stage_and_take_a_compiled_forward():
    """`src.bench latency`: a compiled forward is accepted as it is (a compiled module's truth test goes
    through its model's ``__len__``, which broke every ``*-compile`` row), each stage is timed, and a
    variant whose warm-up fails gets an error row instead of stopping the benchmark."""
    from src.inference import Detector
    from src.latency import Variant, measure
    from src.models.dense import DenseGraspModule
    from src.data.view import View

    view = View(48, 300, "image", "only1")
    model = DenseGraspModule(net="ggcnn", preprocessing=view.to_dict(), backbone_autocast="off").eval()
    compiled = torch.compile(model)     # compiling happens at the first call, which this test never makes
    det = Detector(model, forward=compiled)
    assert det.forward is compiled and det.model is model
    assert Variant(model, "bf16-compile").detector.forward is not model

    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)
    depth = rng.uniform(0.6, 0.8, (480, 640)).astype(np.float32)
    rows = {r["variant"]: r for r in measure(model, rgb, depth, ["fp32-eager", "bf16-eager", "fp32-nonsense"],
                                              runs=3, warmup=1)}
    for name in ("fp32-eager", "bf16-eager"):
        r = rows[name]
        assert 0 < r["fwd_min"] <= r["fwd_med"] <= r["fwd_p95"] and r["pre_med"] > 0 and r["dec_med"] > 0
        assert r["fps"] == pytest.approx(1000 / (r["pre_med"] + r["fwd_med"] + r["dec_med"]), rel=0.5)
    assert "error" in rows["fp32-nonsense"] and "fwd_med" not in rows["fp32-nonsense"]


def test_cornell_quick_trains_on_full_640x480_frames_with_the_label_free_crop(synth_root, tmp_path):
    """experiment=cornell_quick on a set of Cornell's full frames (the synthetic set is 640 x 480, in Cornell's
    layout): the 224 crop at the image centre, fold 0 of an image-wise 5-fold split, scored label-free and
    GT-centred; val/acc_last5 is the mean of the epochs' val/acc."""
    from src.train import train

    cfg = compose_cfg(["experiment=cornell_quick", f"data.root={synth_root}", "view.input_size=32",
                       "model.net.channels=4", "data.batch_size=4", "data.batches_per_epoch=2", "trainer.max_epochs=3",
                       "data.val_batch_size=16", "logger=none", "callbacks.image_grid.every_n_epochs=0",
                       "trainer.enable_progress_bar=false", "record_latency=false"], run_dir=tmp_path / "run")
    record = train(cfg)
    assert record["status"] == "completed"
    assert record["data"]["images"] == {"train": 25, "val": 7, "test": 0}    # 32 images, fold 0 of 5: ceil(32/5)
    m = record["metrics"]
    for key in ("val/acc", "val/acc_top5", "val/acc_constant", "val_gt/acc", "val_gt/acc_constant"):
        assert 0.0 <= m[key] <= 1.0, key
    accs = [r["val/acc"] for r in record["history"]]
    assert len(accs) == 3 and m["val/acc_last5"] == pytest.approx(sum(accs) / 3)
    ck = torch.load(tmp_path / "run" / "checkpoints" / "best.ckpt", map_location="cpu", weights_only=True)
    view = ck["hyper_parameters"]["preprocessing"]
    assert (view["crop_size"], view["crop_center"], view["border"], view["input_size"]) == (224, "image", "constant", 32)


def test_no_data_pixels_get_no_quality_and_export_does_the_same():
    """decode.mask_no_data: where every channel of the view is exactly -1 (a black border or a rotated
    crop's black wedge, 0 in RGB and depth), the quality logit is -30, so no peak sits there; elsewhere
    the maps are the network's own; export's network does the same."""
    from src.models.dense import DenseGraspModule, no_data_pixels

    torch.manual_seed(0)
    kw = dict(net={"name": "unet", "channels": 4}, preprocessing={"input_size": 32, "crop_size": 32, "crop_center": "image",
                                                         "depth": "none"}, backbone_autocast="off")
    plain = DenseGraspModule(**kw).eval()
    masked = DenseGraspModule(**kw, decode={"mask_no_data": True}).eval()
    masked.load_state_dict(plain.state_dict())
    x = torch.rand(2, 3, 32, 32) * 2 - 1
    x[:, :, :, :12] = -1.0                       # columns 0..11: no data
    x[1, 0, 5, 20] = -1.0                        # one channel at its minimum is still data
    hole = no_data_pixels(x)
    assert hole[:, :, :12].all() and not hole[:, :, 12:].any()
    with torch.no_grad():
        a, b = plain(x), masked(x)
        grasps, _ = masked.decode(b)
        net, _ = masked.export_parts()
        exported = net(x)
    assert torch.all(b[:, 0, :, :12] == -30.0)
    torch.testing.assert_close(b[:, 0, :, 12:], a[:, 0, :, 12:])
    torch.testing.assert_close(b[:, 1:], a[:, 1:])
    ok = torch.isfinite(grasps[..., 0])
    assert ok.any() and (grasps[..., 0][ok] >= 12).all()
    torch.testing.assert_close(exported, b, atol=1e-5, rtol=1e-5)


def test_put_back_returns_each_symmetric_views_maps_by_hand():
    """The maps of a grasp rasterised in a mirrored or turned view, put back by ``put_back``, are the maps
    of the grasp itself, for all eight symmetries of the square. By hand (x right, y down): a left-right
    mirror sends (x, y, θ) to (S - 1 - x, y, -θ); a quarter turn (``torch.rot90``'s direction) sends the
    pixel at column x, row y to column y, row S - 1 - x, and the grasp's direction (cos θ, sin θ) to
    (sin θ, -cos θ), so θ to θ - 90°. ``tta_view`` mirrors first, then turns."""
    from src.maps import rasterise
    from src.models.dense import put_back, tta_view

    s = 32
    g = torch.tensor([[[10.0, 14.0, math.radians(25.0), 12.0, 6.0]]])

    def maps(gr):
        t = rasterise(gr, s, 1.0)
        return torch.stack([t["quality"], t["cos2"], t["sin2"], t["width"]], 1)

    def by_hand(x, y, th, turns, mirror):
        if mirror:
            x, th = s - 1 - x, -th
        for _ in range(turns):
            x, y, th = y, s - 1 - x, th - math.pi / 2
        return x, y, th

    x, y, th, w, h = g[0, 0].tolist()
    ref = maps(g)
    assert ref[:, 0].sum() > 20 and ref[:, 2].abs().max() > 0.5      # a real rectangle, a real sin 2θ
    for turns in range(4):
        for mirror in (False, True):
            mx, my, mth = by_hand(x, y, th, turns, mirror)
            view = maps(torch.tensor([[[mx, my, mth, w, h]]]))
            # the view's quality map is the reference's own, moved as tta_view moves pixels
            torch.testing.assert_close(view[:, :1], tta_view(ref[:, :1], turns, mirror), atol=1e-5, rtol=0)
            torch.testing.assert_close(put_back(view, turns, mirror), ref, atol=1e-5, rtol=0)


def test_put_back_returns_a_45_degree_views_maps_by_hand():
    """``decode.tta=rot8``'s views turned by 45° (counter-clockwise on screen, then mirrored and turned as
    ``tta_view`` does): the maps of a grasp rasterised where the turn puts it, put back, are the grasp's own. By
    hand (x right, y down, about the centre m = (S - 1) / 2): a turn by φ sends (x - m, y - m) to
    ((x - m) cos φ + (y - m) sin φ, -(x - m) sin φ + (y - m) cos φ) and θ to θ - φ. Angle and width are constant
    over one rectangle, so they come back exactly; the quality is resampled twice (bilinear), so to 0.05, with
    its peak on the same pixel."""
    from src.maps import rasterise
    from src.models.dense import put_back

    s, m, c = 48, 23.5, math.sqrt(0.5)

    def maps(gr):
        t = rasterise(torch.tensor([[gr]]), s, 0.5, "gaussian")
        return torch.stack([t["quality"], t["cos2"], t["sin2"], t["width"]], 1)

    g = [20.0, 27.0, math.radians(25.0), 14.0, 7.0]
    ref = maps(g)
    inner = ref[0, 0] > 0.3
    assert inner.sum() > 20 and ref[0, 2, inner].abs().min() > 0.5
    for turns in range(4):
        for mirror in (False, True):
            x, y, th, w, h = g
            x, y, th = (x - m) * c + (y - m) * c + m, -(x - m) * c + (y - m) * c + m, th - math.pi / 4
            if mirror:
                x, th = s - 1 - x, -th
            for _ in range(turns):
                x, y, th = y, s - 1 - x, th - math.pi / 2
            back = put_back(maps([x, y, th, w, h]), turns, mirror, True)
            torch.testing.assert_close(back[0, 1:, inner], ref[0, 1:, inner], atol=1e-4, rtol=0)
            assert (back[0, 0] - ref[0, 0]).abs().max() < 0.05
            assert int(back[0, 0].argmax()) == int(ref[0, 0].argmax())


def test_rot8_averages_the_45_degree_views_where_they_saw_the_view():
    """``decode.tta=rot8``: the view's corners, which a 45°-turned view never saw (coverage 0), are the mean of the
    four quarter turns alone (rot4's maps there exactly). The identity as the network, on a bump symmetric under
    every turn (its peak 1 on the centre pixel of an odd square, -1 far off: Eq. 4 leaves it as it is): quality
    and width come back as the bump (to resampling), and cos 2θ and sin 2θ average to 0 exactly, each turn's
    sign cancelled by another's. Export's network gives the same maps."""
    from src.models.dense import TTA_VIEWS, DenseGraspModule, diagonal_coverage, tta_averaged

    torch.manual_seed(0)
    conv = torch.nn.Sequential(torch.nn.Conv2d(3, 8, 3, padding=1), torch.nn.Tanh(), torch.nn.Conv2d(8, 4, 3, padding=1))
    x = torch.rand(2, 3, 33, 33) * 2 - 1
    with torch.no_grad():
        r4, r8 = tta_averaged(conv, x, TTA_VIEWS["rot4"]), tta_averaged(conv, x, TTA_VIEWS["rot8"])
    cover = diagonal_coverage(x)[0, 0]
    assert float(cover[0, 0]) == 0.0 and float(cover[16, 16]) == pytest.approx(1.0)
    corner = cover == 0
    assert corner.sum() > 20
    torch.testing.assert_close(r8[..., corner], r4[..., corner], atol=1e-6, rtol=0)
    assert (r8[..., ~corner] - r4[..., ~corner]).abs().max() > 1e-3         # elsewhere the turned views count
    r = torch.arange(33.0) - 16
    bump = 2 * torch.exp(-(r[None, :] ** 2 + r[:, None] ** 2) / (2 * 4.0 ** 2)) - 1
    v = bump.expand(1, 4, 33, 33).clone()
    with torch.no_grad():
        out = tta_averaged(torch.nn.Identity(), v, TTA_VIEWS["rot8"])
    inside = (r[None, :] ** 2 + r[:, None] ** 2) < 10 ** 2
    assert (out[0, 0][inside] - bump[inside]).abs().max() < 0.05
    assert (out[0, 3][inside] - bump[inside]).abs().max() < 0.05
    torch.testing.assert_close(out[:, 1:3], torch.zeros_like(out[:, 1:3]), atol=1e-6, rtol=0)
    kw = dict(net={"name": "unet", "channels": 4}, preprocessing={"input_size": 32, "crop_size": 32, "crop_center": "image",
                                                         "depth": "none"}, backbone_autocast="off")
    model = DenseGraspModule(**kw, decode={"tta": "rot8"}).eval()
    w = torch.rand(1, 3, 32, 32) * 2 - 1
    with torch.no_grad():
        expect = tta_averaged(model.net, w, TTA_VIEWS["rot8"])
        torch.testing.assert_close(model(w), expect, atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(model.export_parts()[0](w), expect, atol=1e-5, rtol=1e-5)


def test_flip_tta_averages_by_hand_and_export_does_the_same():
    """A network that commutes with every symmetry of the square (a 1x1 convolution) sees no difference
    between θ and -θ, or θ and θ + 90°: with ``decode.tta=flip`` quality, cos 2θ and width are its own and
    sin 2θ averages to 0; with ``flip2`` sin 2θ is (s - s - s) / 3 = -s / 3; with ``rot4`` (quarter turns
    negate both) cos 2θ and sin 2θ are (v - v + v - v) / 4 = 0, and with ``d4`` too. Export's network gives
    the same maps; training ignores tta."""
    from src.models.dense import TTA_VIEWS, DenseGraspModule, tta_averaged

    torch.manual_seed(0)
    conv = torch.nn.Conv2d(3, 4, 1)
    x = torch.rand(2, 3, 16, 16)
    with torch.no_grad():
        plain = conv(x)
        out = {name: tta_averaged(conv, x, TTA_VIEWS[name]) for name in ("flip", "flip2", "rot4", "d4")}
    for o in out.values():
        torch.testing.assert_close(o[:, [0, 3]], plain[:, [0, 3]], atol=1e-6, rtol=1e-6)
    for name in ("flip", "flip2"):
        torch.testing.assert_close(out[name][:, 1], plain[:, 1], atol=1e-6, rtol=1e-6)
    torch.testing.assert_close(out["flip"][:, 2], torch.zeros_like(plain[:, 2]), atol=1e-6, rtol=0)
    torch.testing.assert_close(out["flip2"][:, 2], -plain[:, 2] / 3, atol=1e-6, rtol=1e-6)
    for name in ("rot4", "d4"):
        torch.testing.assert_close(out[name][:, 1:3], torch.zeros_like(plain[:, 1:3]), atol=1e-6, rtol=0)

    kw = dict(net={"name": "unet", "channels": 4}, preprocessing={"input_size": 32, "crop_size": 32, "crop_center": "image",
                                                         "depth": "none"}, backbone_autocast="off")
    model = DenseGraspModule(**kw, decode={"tta": "flip"}).eval()
    v = torch.rand(1, 3, 32, 32) * 2 - 1
    with torch.no_grad():
        net = model.net
        expect = (net(v) + torch.cat([net(v.flip(-1)).flip(-1)[:, :2], -net(v.flip(-1)).flip(-1)[:, 2:3],
                                      net(v.flip(-1)).flip(-1)[:, 3:]], 1)) / 2
        torch.testing.assert_close(model(v), expect, atol=1e-5, rtol=1e-5)
        exported, _ = model.export_parts()
        torch.testing.assert_close(exported(v), expect, atol=1e-5, rtol=1e-5)
        model.train()
        torch.testing.assert_close(model(v), net(v), atol=1e-5, rtol=1e-5)
        # d4, independently: torch.rot90 turns, each turn back adding 180° to 2θ, each mirror negating sin 2θ
        d4 = DenseGraspModule(**kw, decode={"tta": "d4"}).eval()
        d4.net.load_state_dict(net.state_dict())
        total = torch.zeros_like(net(v))
        for k in range(4):
            for m in (False, True):
                o = torch.rot90(d4.net(torch.rot90(v.flip(-1) if m else v, k, (-2, -1))), -k, (-2, -1))
                o = o.flip(-1) if m else o
                sign = torch.tensor([1.0, (-1.0) ** k, (-1.0) ** (k + m), 1.0]).view(1, 4, 1, 1)
                total += o * sign
        torch.testing.assert_close(d4(v), total / 8, atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(d4.export_parts()[0](v), total / 8, atol=1e-5, rtol=1e-5)
    with pytest.raises(Exception, match="unknown model.decode.tta 'rot'"):
        DenseGraspModule(**kw, decode={"tta": "rot"})
    with pytest.raises(Exception, match="unknown model.decode.rank 'mean'; choose one of smoothed, raw"):
        DenseGraspModule(**kw, decode={"rank": "mean"})
