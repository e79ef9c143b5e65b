"""src.evaluate: reproduces training's val/acc from the checkpoint alone; its outputs; checkpoints load anywhere."""

from __future__ import annotations

import csv
import json
import math
import textwrap

import cv2
import numpy as np
import pytest
import torch

from helpers import CONF_DIR, compose_cfg, run_code, run_module, tiny_overrides

# enough training for a non-zero val/acc on the 16 validation images (about 25 s on 2 cores)
TRAIN = ["data.val_fraction=0.5", "data.batch_size=16", "data.batches_per_epoch=15", "data.val_batch_size=16",
         "trainer.max_epochs=4", "optimizer.lr=1e-3", "augmentation=none"]


def data_overrides(root) -> list[str]:
    """The evaluation's data settings: those the run was trained with."""
    return ["data=cornell", f"data.root={root}", "data.val_fraction=0.5", "data.val_batch_size=16"]


@pytest.fixture(scope="module")
def trained(synth_root, tmp_path_factory):
    from src.train import train

    run = tmp_path_factory.mktemp("evaluate_run")
    record = train(compose_cfg(tiny_overrides(synth_root) + TRAIN, run_dir=run))
    assert record["status"] == "completed"
    return run, record


def eval_cfg(overrides):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="evaluate", overrides=list(overrides))


def test_wilson_interval():
    from src.evaluate import wilson_interval

    lo, hi = wilson_interval(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    assert wilson_interval(0, 4) == (0.0, pytest.approx(0.4899, abs=1e-4))
    assert wilson_interval(10, 10)[1] == pytest.approx(1.0) and all(math.isnan(v) for v in wilson_interval(0, 0))


def test_cli_reproduces_best_val_acc_and_writes_outputs(trained, synth_root, tmp_path):
    run, record = trained
    best = next(r for r in record["history"] if r["epoch"] == record["best_epoch"])
    out = tmp_path / "eval"
    p = run_module("src.evaluate", [f"ckpt={run / 'checkpoints' / 'best.ckpt'}", *data_overrides(synth_root),
                                    f"out={out}"], cwd=tmp_path, timeout=180)
    assert p.returncode == 0, p.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["n_images"] == 16 and m["split"] == "val" and m["crop_center"] == "gt"
    assert m["accuracy"] == best["val/acc"]                     # exact: same model, views, metric
    assert m["loss"] == pytest.approx(best["val/loss"], rel=1e-5)  # the preprocessing is the training's
    if m["accuracy"] == 0:
        pytest.skip("training reached val/acc 0 on this machine: the accuracy match is trivial here")
    lo, hi = m["accuracy_ci95"]
    assert lo <= m["accuracy"] <= hi
    assert set(m["accuracy_by_iou"]) == {"0.20", "0.25", "0.30", "0.35"}
    assert m["accuracy_by_iou"]["0.25"] == m["accuracy"] == m["accuracy_by_angle"]["30"]
    assert m["accuracy_by_iou"]["0.20"] >= m["accuracy"] >= m["accuracy_by_iou"]["0.35"]
    assert "optimistic" in m["crop_center_note"] and m["checkpoint"].endswith("best.ckpt")
    assert 0 <= m["mean_best_iou"] <= 1 and 0 <= m["mean_angle_error_deg"] <= 90

    rows = list(csv.DictReader((out / "predictions.csv").open()))
    assert len(rows) == 16 and sum(int(r["success"]) for r in rows) == m["n_correct"]
    # every failure has one kind, in the CSV and counted in metrics.json; top-5 minus top-1 is what it recovers
    f = m["failures"]
    assert f["n"] == 16 - m["n_correct"] == sum(f["kinds"].values())
    assert all((r["failure"] == "") == (r["success"] == "1") for r in rows)
    assert {c: sum(r["failure"] == c for r in rows) for c in f["kinds"]} == f["kinds"]
    # a regressor has no quality map: no near ties, and the CSV's quality columns are empty
    assert "near_ties" not in f and all(r["top_quality"] == r["label_quality"] == "" for r in rows)
    (k, recovered), = f["recovered_by_top_k"].items()
    assert int(k) == min(5, m["rectangles_per_image"])          # this regressor gives one rectangle: k = 1, none
    assert recovered == round(m["accuracy_top_k"][k] * 16) - m["n_correct"]
    # original-pixel columns are the view-pixel ones through the inverse view (geometry module)
    from src.grasp import invert, transform_grasps, view_matrix
    r = rows[0]
    view = np.array([float(r["view_x"]), float(r["view_y"]), math.radians(float(r["view_theta_deg"])),
                     float(r["view_w"]), float(r["view_h"])])
    orig = transform_grasps(view, invert(view_matrix((float(r["crop_cx"]), float(r["crop_cy"])), 300, 64)))
    np.testing.assert_allclose(orig[[0, 1, 3, 4]], [float(r[k]) for k in ("x", "y", "w", "h")], atol=1e-2)
    assert float(r["w"]) == pytest.approx(float(r["view_w"]) * 300 / 64, rel=1e-3)
    img = cv2.imread(str(out / "gallery.png"))
    assert img is not None and img.shape[1] > 2 * img.shape[0] * 0.9
    assert "Traceback" not in p.stderr


def test_last_ckpt_reproduces_last_epoch_and_other_centres(trained, synth_root, tmp_path):
    from src.evaluate import evaluate

    run, record = trained
    last = record["history"][-1]
    m = evaluate(eval_cfg([f"ckpt={run / 'checkpoints' / 'last.ckpt'}", *data_overrides(synth_root),
                           f"out={tmp_path / 'gt'}"]))
    assert m["accuracy"] == last["val/acc"] and m["loss"] == pytest.approx(last["val/loss"], rel=1e-5)
    d = evaluate(eval_cfg([f"ckpt={run / 'checkpoints' / 'last.ckpt'}", *data_overrides(synth_root),
                           "crop_center=depth", "split=all", f"out={tmp_path / 'depth'}"]))
    assert d["crop_center"] == "depth" and d["n_images"] == 32 and d["parts"] == ["train", "val"]
    rows = list(csv.DictReader((tmp_path / "depth" / "predictions.csv").open()))
    centres = np.array([[float(r["crop_cx"]), float(r["crop_cy"])] for r in rows])
    assert not np.allclose(centres, [320, 240])                   # found per image, not the image centre
    # objects stand within 94 px of it (plan.PLACEMENT_HALF_RANGE), and a footprint's centroid lies within half
    # the object's size (at most 105 px) of the object's centre
    assert np.abs(centres - [320, 240]).max() < 94 + 105


def test_bad_split_and_centre_are_clear_errors(trained, synth_root, tmp_path, capsys):
    from src.evaluate import _main

    run, _ = trained
    ckpt = run / "checkpoints" / "last.ckpt"
    for extra, words in ((["split=test"], "no test split"), (["crop_center=point"], "crop_center must be"),
                         ([f"ckpt={tmp_path / 'missing.ckpt'}"], "does not exist")):
        with pytest.raises(SystemExit) as exc:
            _main(eval_cfg([f"ckpt={ckpt}", *data_overrides(synth_root), f"out={tmp_path / 'x'}", *extra]))
        assert exc.value.code == 2 and words in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_checkpoint_loads_anywhere_without_downloads(trained, tmp_path):
    """A fresh process, another cwd, weights_only=True; a pretrained=True record never downloads."""
    run, _ = trained
    ckpt = torch.load(run / "checkpoints" / "best.ckpt", map_location="cpu", weights_only=True)
    ckpt["hyper_parameters"]["pretrained"] = True       # as a run with ImageNet weights would record
    path = tmp_path / "pretrained.ckpt"
    torch.save(ckpt, path)
    code = textwrap.dedent(f"""
        import torch, torch.hub, torchvision.models._api as api
        def no_download(*a, **k):
            raise RuntimeError("download attempted")
        torch.hub.load_state_dict_from_url = api.load_state_dict_from_url = no_download
        torch.hub.download_url_to_file = no_download
        from src.models.module import GraspModule
        from src.inference import load_model
        m = GraspModule.load_from_checkpoint({str(run / 'checkpoints' / 'best.ckpt')!r}, weights_only=True)
        p = load_model({str(path)!r})
        x = torch.zeros(1, 3, 64, 64)
        with torch.no_grad():
            assert torch.equal(m.eval()(x), p(x))
        print("ok", p.hparams.preprocessing["input_size"])
    """)
    p = run_code(code, cwd=tmp_path, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["ok", "64"]


def test_the_run_records_its_label_free_score(trained, synth_root, tmp_path):
    """A GT-centred run also scores its best checkpoint label-free (image-centred crop); src.evaluate,
    which builds the image-centred views from scratch, gives the same accuracy, and the floor is the
    mean training target scored on those views."""
    from src.evaluate import evaluate
    from src.grasp import corners_to_grasps, transform_points
    from src.metrics import fixed_grasp_floor
    from src.build import build_datamodule

    run, record = trained
    other = record["other_protocol"]
    assert other["protocol"] == "label_free" and other["crop_center"] == "image"
    got = record["metrics"]["val_labelfree/acc"]
    m = evaluate(eval_cfg([f"ckpt={run / 'checkpoints' / 'best.ckpt'}", *data_overrides(synth_root),
                           "crop_center=image", f"out={tmp_path / 'lf'}"]))
    assert m["crop_center"] == "image" and m["accuracy"] == pytest.approx(got)
    dm = build_datamodule(compose_cfg(tiny_overrides(synth_root) + TRAIN))
    dm.setup("fit")
    val = dm.stores["val"]
    centre = (320.0, 240.0)                              # the 640 x 480 image centre, by hand
    val_grasps = [corners_to_grasps(transform_points(p, dm.view.matrix(centre))) for p in val.positives]
    floor = fixed_grasp_floor(dm.plain_view_grasps("train"), val_grasps, 64, True, "sincos")
    assert record["metrics"]["val_labelfree/acc_constant"] == pytest.approx(floor["acc"])
    # evaluate scores a checkpoint as the training scored it after fit: the same floor, under either crop
    assert m["fixed_grasp_floor"]["acc"] == pytest.approx(floor["acc"])
    assert m["fixed_grasp_floor"]["grasp"] == floor["grasp"]
    gt = evaluate(eval_cfg([f"ckpt={run / 'checkpoints' / 'best.ckpt'}", *data_overrides(synth_root),
                            f"out={tmp_path / 'gt'}"]))
    assert gt["crop_center"] == "gt"
    # the run's own floor, by hand: train and val grasps in views centred on the mean of each image's corners
    train = dm.stores["train"]
    by_hand = [[corners_to_grasps(transform_points(p, dm.view.matrix(p.reshape(-1, 2).mean(0))))
                for p in s.positives] for s in (train, val)]
    gt_floor = fixed_grasp_floor(*by_hand, 64, True, "sincos")
    assert record["metrics"]["val/acc_constant"] == pytest.approx(gt_floor["acc"])
    assert gt["fixed_grasp_floor"]["acc"] == pytest.approx(gt_floor["acc"])
    assert gt["fixed_grasp_floor"]["grasp"] == gt_floor["grasp"]


def test_jacquard_output_reads_back_to_the_rectangles(synth_root, tmp_path):
    """``jacquard_output=DIR``: one Jacquard grasps file per image that the project's reader reads back to
    the detected rectangles, worked out by hand for a checkpoint whose K = 3 outputs are fixed: on the
    640 x 480 synthetic images, scaled by 1024 / 640 into Jacquard's frame; on 1024 x 1024 Jacquard views,
    as they are, in Jacquard's <view>_<hash>_grasps.txt files."""
    from test_jacquard import write_view
    from helpers import CROP, K_GRASPS, K_LOGITS, SIZE, make_checkpoint

    from src.data.jacquard import read_grasps
    from src.evaluate import evaluate

    ckpt = make_checkpoint(tmp_path / "k.ckpt", K_GRASPS, logits=K_LOGITS)
    k = CROP / SIZE

    def by_hand(cx, cy, scale):                       # most confident first: logits 2.0, 0.5, -1.0
        return np.array([((cx - CROP / 2 + x * k) * scale, (cy - CROP / 2 + y * k) * scale, t, w * k * scale,
                          h * k * scale) for x, y, t, w, h in (K_GRASPS[j] for j in (1, 0, 2))])

    out = tmp_path / "jo"
    m = evaluate(eval_cfg([f"ckpt={ckpt}", *data_overrides(synth_root), "crop_center=image", f"out={tmp_path / 'e'}",
                           f"jacquard_output={out}", "jacquard_grasps=3"]))
    files = sorted(out.iterdir())
    rows = list(csv.DictReader((tmp_path / "e" / "predictions.csv").open()))
    assert [f.name for f in files] == sorted(f"{r['image']}_grasps.txt" for r in rows) and len(files) == 16
    assert m["jacquard_output"]["frame_scale"] == [1.6] and m["jacquard_output"]["grasps_per_file"] == 3
    expect = by_hand(320, 240, 1024 / 640)
    for f in files:
        np.testing.assert_allclose(read_grasps(f).grasps, expect, atol=0.006)   # two decimals in the file
    line = files[0].read_text().splitlines()[0]
    assert line == "%.2f;%.2f;%.2f;%.2f;%.2f" % (*expect[0, :2], math.degrees(expect[0, 2]), *expect[0, 3:])
    assert m["jacquard_output"]["left_out"] == 0

    # the second-ranked output with a negative opening: the metric cannot match it, so the files leave it out (the
    # reader refuses a side <= 0; its absolute value would be a rectangle the metric fails) and count it
    bent = [K_GRASPS[0][:3] + (-K_GRASPS[0][3], K_GRASPS[0][4]), K_GRASPS[1], K_GRASPS[2]]
    ckpt = make_checkpoint(tmp_path / "neg.ckpt", bent, logits=K_LOGITS)
    out = tmp_path / "jo_neg"
    m = evaluate(eval_cfg([f"ckpt={ckpt}", *data_overrides(synth_root), "crop_center=image", f"out={tmp_path / 'en'}",
                           f"jacquard_output={out}", "jacquard_grasps=3"]))
    assert m["jacquard_output"]["left_out"] == 16
    for f in out.iterdir():
        np.testing.assert_allclose(read_grasps(f).grasps, expect[[0, 2]], atol=0.006)

    root = tmp_path / "jacquard"
    for obj in ("aaa111", "bbb222"):
        write_view(root / obj, obj, 0, size=1024)
    out = tmp_path / "jo1024"
    m = evaluate(eval_cfg([f"ckpt={ckpt}", "data=jacquard", f"data.root={root}", "data.val_fraction=0.5",
                           "split=all", "crop_center=image", f"out={tmp_path / 'e1024'}", f"jacquard_output={out}"]))
    assert sorted(f.name for f in out.iterdir()) == ["0_aaa111_grasps.txt", "0_bbb222_grasps.txt"]
    assert m["jacquard_output"]["frame_scale"] == [1.0]
    for f in out.iterdir():                           # the top one only, by default
        np.testing.assert_allclose(read_grasps(f).grasps, by_hand(512, 512, 1.0)[:1], atol=0.006)
