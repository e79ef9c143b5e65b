"""Sweep reports: numbers equal to the jobs' metrics.json, failures listed, plots drawn, never half written."""

from __future__ import annotations

import csv
import importlib.util
import json
import logging
import math
import statistics
from pathlib import Path

import pytest

from helpers import run_cli, tiny_overrides
from src import report as R
from src.report import render
from src.report.__main__ import main

HAS_MPL = importlib.util.find_spec("matplotlib") is not None


def _csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _metrics(sweep: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(sweep.glob("*/metrics.json"))]


def _sweep_args(root, sweep_dir, *extra):
    return [*tiny_overrides(root), "trainer.max_epochs=2", "threads=1", "hydra.sweep.dir=" + str(sweep_dir),
            "hydra.sweep.subdir=${hydra.job.num}", *extra]


# --------------------------------------------------------------------------- real sweeps (subprocess)

@pytest.fixture(scope="module")
def sweep(synth_root, tmp_path_factory):
    """``experiment=improved`` with two axes overridden on the command line: 2 configurations x 2 seeds."""
    sweep_dir = tmp_path_factory.mktemp("sweep") / "multirun"
    res = run_cli(["experiment=improved", *_sweep_args(synth_root, sweep_dir, "output_norm=true,false",
                                                       "seed=0,1")], multirun=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    return sweep_dir


def test_report_rows_equal_the_jobs_metrics(sweep, tmp_path):
    # written by ReportCallback at the end of the multirun
    for name in ("report.md", "report.csv", "gains.csv"):
        assert (sweep / name).is_file(), name
    records = _metrics(sweep)
    assert len(records) == 4 and all(r["status"] == "completed" for r in records)
    assert {r["config"]["experiment"] for r in records} == {"improved"}

    # and by the command line, into another folder: the same rows
    assert main([str(sweep), "--out", str(tmp_path / "out")]) == 0
    rows = _csv(tmp_path / "out" / "report.csv")
    assert rows == _csv(sweep / "report.csv")
    assert len(rows) == 2
    assert [r["output_norm"] for r in rows] == ["true", "false"]
    for row in rows:
        norm = row["output_norm"] == "true"
        jobs = [r for r in records if r["config"]["output_norm"] is norm]
        acc = [j["metrics"]["val/acc"] for j in jobs]
        assert row["experiment"] == "improved" and row["n"] == "2" and row["status"] == "2/2 ok"
        assert row["crop_center"] == "gt" and row["crop_protocol"] == R.CROP_LABELS["gt"]
        assert float(row["val_acc_mean"]) == pytest.approx(statistics.fmean(acc), abs=1e-12)
        assert float(row["val_acc_min"]) == pytest.approx(min(acc), abs=1e-12)
        assert float(row["val_acc_max"]) == pytest.approx(max(acc), abs=1e-12)
        assert float(row["val_acc_std"]) == pytest.approx(statistics.stdev(acc), abs=1e-12)
        assert float(row["val_acc_best_mean"]) == pytest.approx(
            statistics.fmean(j["metrics"]["val/acc_best"] for j in jobs), abs=1e-12)
        assert float(row["wall_time_s_mean"]) == pytest.approx(statistics.fmean(j["wall_time_s"] for j in jobs))
        assert row["replicates"] == "0;1"
    gains = _csv(sweep / "gains.csv")
    assert [g["gain"] for g in gains] == ["output normalisation (true − false)"]
    by = {(r["config"]["output_norm"], r["config"]["seed"]): r["metrics"]["val/acc"] for r in records}
    diffs = [100 * (by[(True, s)] - by[(False, s)]) for s in (0, 1)]
    assert float(gains[0]["gain_pp_mean"]) == pytest.approx(statistics.fmean(diffs), abs=1e-9)
    assert gains[0]["paired"] == "True" and gains[0]["n"] == "2"

    md = (sweep / "report.md").read_text()
    assert "## improved" in md and "| output_norm | crop protocol | n |" in md
    assert "Sweep command:" in md and "experiment=improved" in md and "output_norm=true,false" in md
    assert "Git commit:" in md and "Generated:" in md
    assert str(records[0]["data"]["root"]) in md and "Synthetic data" in md
    assert R.CROP_LABELS["gt"] in md
    assert "Table III" in md and "84.76" in md
    assert "the field on Cornell" not in md        # its figures stand beside real-data sweeps only
    assert "2/2 ok" in md
    if HAS_MPL:
        assert "![accuracy per configuration, improved](plots/acc_improved.png)" in md
        assert "![validation accuracy per epoch, improved](plots/curves_improved.png)" in md
    else:
        assert "plots skipped" in md
    assert not list(sweep.glob(".*.tmp")) and not list((sweep / "plots").glob(".*.tmp"))


def test_report_plots_are_drawn(sweep):
    import cv2

    pytest.importorskip("matplotlib", reason='pip install -e ".[report]"')

    for name in ("acc_improved.png", "curves_improved.png"):
        img = cv2.imread(str(sweep / "plots" / name))
        assert img is not None, name
        h, w, _ = img.shape
        assert w >= 600 and h >= 450, (name, img.shape)
        assert float(img.std()) > 10.0, name                       # not blank
        assert len({tuple(p) for p in img.reshape(-1, 3)[::7]}) > 20, name   # not one or two colours


def test_failed_job_is_listed_and_the_sweep_completes(synth_root, tmp_path):
    sweep_dir = tmp_path / "multirun"
    res = run_cli(["experiment=paper", *_sweep_args(synth_root, sweep_dir, "data.crop_size=300,0", "seed=0")],
                  multirun=True, timeout=240)
    # every job ran and the report is written; then the failure sets the exit status (tests/integration/test_sweep_faults.py)
    assert res.returncode == 1, res.stderr[-3000:]
    assert res.stderr.strip().splitlines()[-1].startswith("1 of 2 jobs failed")
    statuses = sorted(r["status"] for r in _metrics(sweep_dir))
    assert statuses == ["completed", "failed"]
    md = (sweep_dir / "report.md").read_text()
    assert "Failed jobs (1 of 2)" in md
    assert "data.crop_size must be a positive integer" in md and "data.crop_size=0" in md
    rows = {r["data.crop_size"]: r for r in _csv(sweep_dir / "report.csv")}
    assert rows["0"]["status"] == "0/1 ok, 1 failed" and rows["0"]["val_acc_mean"] == ""
    assert rows["300"]["status"] == "1/1 ok" and rows["300"]["val_acc_mean"] != ""


# --------------------------------------------------------------------------- fabricated sweeps (fast)

def fake_job(root: Path, num: int, overrides: dict, settings: dict, acc: float | None, status="completed",
             error=None, epochs=3, test_acc=None, metrics_json=True, metrics=None, record=None) -> Path:
    name = f"{num}_" + ",".join(f"{k}={v}" for k, v in overrides.items() if k != "experiment")
    d = root / name
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "overrides.yaml").write_text("".join(f"- {k}={v}\n" for k, v in overrides.items()))
    if not metrics_json:
        return d
    config = {"experiment": None, "backbone": "alexnet", "pretrained": True, "freeze": True, "bn": "eval",
              "pool": "native", "depth": "blue", "augmentation": "rotate_zoom", "output_norm": True,
              "angle": "sincos", "out_activation": "tanh", "seed": 0, "split": "sequential", "fold": 0, "folds": 1,
              "crop_center": "gt", "eval_augment": False, "lr": 5e-4, "max_epochs": 25, "batch_size": 128,
              "batches_per_epoch": 100, **settings}
    rec = {"status": status, "config": config, "wall_time_s": 10.0 + num,
           "data": {"source": "cornell", "root": "/data/cornell", "images": {"train": 796, "val": 89, "test": 0}}}
    if status == "completed":
        rec["metrics"] = {"val/acc": acc, "val/acc_best": min(1.0, acc + 0.01), "val/loss": 0.1, "train/loss": 0.1}
        if test_acc is not None:
            rec["metrics"]["test/acc"] = test_acc
        rec["metrics"].update(metrics or {})
        rec["best_epoch"] = epochs - 1
        rec["history"] = [{"epoch": e, "val/acc": acc * (e + 1) / epochs} for e in range(epochs)]
    else:
        rec["error"] = error
    rec.update(record or {})
    (d / "metrics.json").write_text(json.dumps(rec))
    return d


ABLATION = {  # (depth, output_norm, augmentation) -> accuracy without seed noise
    ("blue", True, "rotate_zoom"): 0.85, ("none", False, "none"): 0.80, ("none", True, "rotate_zoom"): 0.82,
    ("blue", False, "rotate_zoom"): 0.50, ("blue", True, "none"): 0.83,
}
NOISE = {0: 0.0, 1: 0.02, 2: -0.01}


@pytest.fixture
def ablation_sweep(tmp_path):
    root = tmp_path / "ablation"
    num = 0
    for (depth, norm, aug), acc in ABLATION.items():
        for seed, noise in NOISE.items():
            # seed 2 of the baseline makes the pairing non-trivial: noise differs by config there
            extra = 0.03 if (depth, aug, seed) == ("none", "none", 2) else 0.0
            fake_job(root, num, {"experiment": "paper_ablation", "depth": depth, "output_norm": str(norm).lower(),
                                 "augmentation": aug, "seed": seed},
                     {"experiment": "paper_ablation", "depth": depth, "output_norm": norm, "augmentation": aug,
                      "seed": seed}, acc + noise + extra)
            num += 1
    # a crashed job of the full configuration (seed 3): no metrics.json
    fake_job(root, num, {"experiment": "paper_ablation", "depth": "blue", "output_norm": "true",
                         "augmentation": "rotate_zoom", "seed": 3}, {}, None, metrics_json=False)
    return root


def _acc(depth, norm, aug, seed):
    extra = 0.03 if (depth, aug, seed) == ("none", "none", 2) else 0.0
    return ABLATION[(depth, norm, aug)] + NOISE[seed] + extra


def test_ablation_rows_and_gains(ablation_sweep, tmp_path):
    out = tmp_path / "out"
    assert main([str(ablation_sweep), "--out", str(out), "--no-plots"]) == 0
    rows = _csv(out / "report.csv")
    assert len(rows) == len(ABLATION)
    full = next(r for r in rows if (r["depth"], r["output_norm"], r["augmentation"]) == ("blue", "true", "rotate_zoom"))
    vals = [_acc("blue", True, "rotate_zoom", s) for s in NOISE]
    assert float(full["val_acc_mean"]) == pytest.approx(statistics.fmean(vals))
    assert float(full["val_acc_std"]) == pytest.approx(statistics.stdev(vals))
    assert float(full["val_acc_min"]) == pytest.approx(min(vals))
    assert float(full["val_acc_max"]) == pytest.approx(max(vals))
    assert full["status"] == "3/4 ok, 1 no result" and full["n"] == "4"
    # the paper's pipeline with AlexNet: Table II beside ours
    assert (full["paper_min"], full["paper_mean"], full["paper_max"]) == ("0.796", "0.845", "0.887")

    gains = {g["gain"]: g for g in _csv(out / "gains.csv")}
    g = gains["full pipeline − baseline (all three improvements removed)"]
    diffs = [100 * (_acc("blue", True, "rotate_zoom", s) - _acc("none", False, "none", s)) for s in NOISE]
    assert float(g["gain_pp_mean"]) == pytest.approx(statistics.fmean(diffs))
    assert float(g["gain_pp_std"]) == pytest.approx(statistics.stdev(diffs))
    assert g["n"] == "3" and g["paired"] == "True" and g["paper_claim_pp"] == "+4.3"
    g = gains["output normalisation (full − output_norm=false)"]
    assert float(g["gain_pp_mean"]) == pytest.approx(35.0)
    assert float(gains["depth in blue (full − depth=none)"]["gain_pp_mean"]) == pytest.approx(3.0)
    assert float(gains["augmentation (full − augmentation=none)"]["gain_pp_mean"]) == pytest.approx(2.0)
    assert "zoom on top of rotation (full − augmentation=rotate)" not in gains     # not in this sweep

    md = (out / "report.md").read_text()
    assert "## paper_ablation" in md and f"{statistics.fmean(diffs):+.1f} ± " in md and "| +4.3 |" in md
    assert "Failed jobs (1 of 16)" in md and "no metrics.json" in md
    assert "## Summary: the paper and ours" in md and "79.6 / 84.5 / 88.7" in md
    assert "Synthetic data" not in md


def test_paired_and_unpaired_gain():
    def row(accs: dict):
        jobs = [R.Job(path=Path(f"/x/{s}"), num=s, overrides={}, settings={"seed": s, "fold": 0},
                      status="completed", metrics={"val/acc": a}) for s, a in accs.items()]
        return R.Row(group="g", key={}, crop_center="gt", jobs=jobs)

    mean, std, n, paired = R.gain_between(row({0: 0.8, 1: 0.9, 2: 0.7}), row({1: 0.8, 2: 0.5, 5: 0.1}))
    assert paired and n == 2 and mean == pytest.approx(15.0) and std == pytest.approx(statistics.stdev([10, 20]))
    mean, std, n, paired = R.gain_between(row({0: 0.8, 1: 0.9}), row({2: 0.5, 3: 0.7}))
    assert not paired and n == 2 and mean == pytest.approx(25.0)
    assert std == pytest.approx(100 * math.sqrt(statistics.variance([0.8, 0.9]) + statistics.variance([0.5, 0.7])))


def test_backbones_paper_columns_test_acc_and_crop_labels(tmp_path):
    root = tmp_path / "sweep"
    num = 0
    for backbone, acc in (("alexnet", 0.84), ("vgg19_bn", 0.80), ("resnet50", 0.60)):
        for crop in ("gt", "image"):
            for seed in (0, 1):
                fake_job(root, num, {"experiment": "paper_backbones", "backbone": backbone, "data.crop_center": crop,
                                     "seed": seed},
                         {"experiment": "paper_backbones", "backbone": backbone, "crop_center": crop, "seed": seed},
                         acc - (0.1 if crop == "image" else 0) + 0.01 * seed, test_acc=acc - 0.02)
                num += 1
    out = R.write_report(root, tmp_path / "out")
    rows = _csv(tmp_path / "out" / "report.csv")
    assert [(r["backbone"], r["data.crop_center"]) for r in rows] == [
        (b, c) for b in ("alexnet", "vgg19_bn", "resnet50") for c in ("gt", "image")]
    by = {(r["backbone"], r["crop_center"]): r for r in rows}
    assert by[("resnet50", "image")]["paper_mean"] == "0.546"
    assert by[("resnet50", "image")]["crop_protocol"] == R.CROP_LABELS["image"]
    assert float(by[("vgg19_bn", "gt")]["test_acc_mean"]) == pytest.approx(0.78)
    md = out.read_text()
    assert "test mean %" in md and "paper mean %" in md
    assert R.CROP_LABELS["image"] in md and R.CROP_LABELS["gt"] in md
    gains = {(g["gain"], g["stratum"]): g for g in _csv(tmp_path / "out" / "gains.csv")}
    assert float(gains[("AlexNet − ResNet50", "data.crop_center=gt")]["gain_pp_mean"]) == pytest.approx(24.0)
    if HAS_MPL:
        for png in ("plots/acc_paper_backbones.png", "plots/curves_paper_backbones.png"):
            assert (tmp_path / "out" / png).stat().st_size > 5000
            assert f"]({png})" in md


def test_cli_help_and_errors(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0 and "SWEEP_DIR" in capsys.readouterr().out
    assert main([str(tmp_path / "nope")]) == 2
    (tmp_path / "empty").mkdir()
    assert main([str(tmp_path / "empty")]) == 2
    assert not (tmp_path / "empty" / "report.md").exists()


def test_callback_never_raises(tmp_path, caplog, monkeypatch):
    from omegaconf import OmegaConf

    (tmp_path / "empty").mkdir()
    cfg = OmegaConf.create({"hydra": {"sweep": {"dir": str(tmp_path / "empty")},
                                      "overrides": {"hydra": [], "task": ["seed=0,1"]}}})
    with caplog.at_level(logging.ERROR, logger="src.report"):
        R.ReportCallback().on_multirun_end(cfg)
    assert "could not be written" in caplog.text

    fake_job(tmp_path / "sweep", 0, {"seed": 0}, {"seed": 0}, 0.5)
    monkeypatch.setattr(render, "compute_gains", lambda g: 1 / 0)
    cfg.hydra.sweep.dir = str(tmp_path / "sweep")
    R.ReportCallback().on_multirun_end(cfg)                 # logs the error, raises nothing
    assert not (tmp_path / "sweep" / "report.md").exists()  # and leaves no half report
    monkeypatch.undo()
    monkeypatch.setattr(render, "plot_curves", lambda g: 1 / 0)   # a failing plot costs the plots only
    R.ReportCallback().on_multirun_end(cfg)
    md = (tmp_path / "sweep" / "report.md").read_text()
    assert "seed=0,1" in md and "| 50.0 |" in md
    if HAS_MPL:
        assert "plots failed: ZeroDivisionError" in md
        assert not (tmp_path / "sweep" / "plots").exists()


# --------------------------------------------------------------------------- optional columns (hand-made records)

def _md_table(md: str, section: str) -> list[dict]:
    """The first table under ``## section`` of a report, as one dict per line (header -> cell)."""
    lines = md.split(f"## {section}\n", 1)[1].splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("|"))
    table = []
    for ln in lines[start:]:
        if not ln.startswith("|"):
            break
        table.append([c.strip() for c in ln.strip("|").split(" | ")])
    header, body = table[0], table[2:]
    return [dict(zip(header, r)) for r in body]


def test_topk_and_label_free_columns(tmp_path):
    """top-5 beside top-1, label-free accuracy and its floor beside the GT-centred floor; blank where absent."""
    root = tmp_path / "sweep"
    acc = {(True, 0): 0.80, (True, 1): 0.70, (False, 0): 0.50, (False, 1): 0.40}
    num = 0
    for norm in (True, False):
        for seed in (0, 1):
            a = acc[(norm, seed)]
            extra = {"val/acc_constant": 0.30}
            if norm:   # only this configuration's checkpoints were re-evaluated
                extra.update({"val/acc_top5": a + 0.10, "val_labelfree/acc": a - 0.20,
                              "val_labelfree/acc_top5": a - 0.10, "val_labelfree/acc_constant": 0.05 + 0.1 * seed})
            fake_job(root, num, {"output_norm": str(norm).lower(), "seed": seed},
                     {"output_norm": norm, "seed": seed}, a, metrics=extra)
            num += 1
    out = tmp_path / "out"
    assert main([str(root), "--out", str(out), "--no-plots"]) == 0
    md = (out / "report.md").read_text()
    assert ("| output_norm | crop protocol | n | mean % | std | min % | max % | top-5 % | best epoch % | "
            "fixed-grasp floor % | label-free % | label-free top-5 % | label-free floor % | paper min % |") in md
    rows = {r["output_norm"]: r for r in _md_table(md, "sweep")}
    assert rows["true"]["mean %"] == "75.0" and rows["true"]["top-5 %"] == "85.0"
    assert rows["true"]["label-free %"] == "55.0" and rows["true"]["label-free top-5 %"] == "65.0"
    assert rows["true"]["fixed-grasp floor %"] == "30.0" and rows["true"]["label-free floor %"] == "10.0"
    assert rows["false"]["top-5 %"] == "–" and rows["false"]["label-free %"] == "–"
    assert rows["false"]["fixed-grasp floor %"] == "30.0"
    assert "*label-free*" in md

    csv_rows = {r["output_norm"]: r for r in _csv(out / "report.csv")}
    t, f = csv_rows["true"], csv_rows["false"]
    assert float(t["val_acc_top5_mean"]) == pytest.approx(0.85)
    assert float(t["val_labelfree_acc_mean"]) == pytest.approx(0.55)
    assert float(t["val_labelfree_acc_top5_mean"]) == pytest.approx(0.65)
    assert float(t["val_labelfree_acc_constant_mean"]) == pytest.approx(0.10)
    assert float(f["val_acc_constant_mean"]) == pytest.approx(0.30)
    assert f["val_acc_top5_mean"] == f["val_labelfree_acc_mean"] == f["val_labelfree_acc_constant_mean"] == ""


def test_gt_centred_columns_of_label_free_jobs_and_assignment_gains(tmp_path):
    """A label-free job's checkpoint scored again with the GT-centred crop: its own columns and note; the
    grasp_assignment experiment gets its nearest - random and 5 - 1 hypotheses gains, paired by seed."""
    root = tmp_path / "sweep"
    num = 0
    for assign, base in (("random", 0.20), ("nearest", 0.30)):
        for seed in (0, 1):
            a = base + 0.02 * seed
            fake_job(root, num, {"model.assign": assign, "seed": seed},
                     {"experiment": "grasp_assignment", "assign": assign, "seed": seed, "crop_center": "image"}, a,
                     metrics={"val/acc_constant": 0.07, "val_gt/acc": a + 0.05, "val_gt/acc_constant": 0.24})
            num += 1
    out = tmp_path / "out"
    assert main([str(root), "--out", str(out), "--no-plots"]) == 0
    md = (out / "report.md").read_text()
    rows = {r["model.assign"]: r for r in _md_table(md, "grasp_assignment")}
    assert rows["nearest"]["mean %"] == "31.0" and rows["nearest"]["GT-centred %"] == "36.0"
    assert rows["random"]["GT-centred floor %"] == "24.0" and rows["random"]["fixed-grasp floor %"] == "7.0"
    assert "*GT-centred*" in md and "*label-free*" not in md
    gain = next(ln for ln in md.splitlines() if ln.startswith("| assign nearest − random"))
    assert "| 31.0 | 21.0 | +10.0 ± 0.0 | 2 | by seed |" in gain


def test_model_family_columns_and_old_records(tmp_path):
    """Parameter counts and batch-1 latency where the records carry them; no such columns where none does."""
    root = tmp_path / "families"
    families = {"small": (680_000, 12_345, 1.0), "large": (61_100_000, 2_000_000, 7.0)}
    num = 0
    for family, (params, trainable, latency) in families.items():
        for seed in (0, 1):
            fake_job(root, num, {"model.family": family, "seed": seed}, {"family": family, "seed": seed},
                     0.6 + 0.01 * seed,
                     record={"model": {"family": family, "parameters": params, "trainable_parameters": trainable},
                             "latency_ms": {"batch1_forward_median": latency + 0.5 * seed, "batch1_forward_p90": 99.0},
                             "wall_time_s": 100.0 + 20 * seed})
            num += 1
    out = tmp_path / "out"
    assert main([str(root), "--out", str(out), "--no-plots"]) == 0
    md = (out / "report.md").read_text()
    assert "| parameters | trainable parameters | wall time | latency ms (batch 1) | status |" in md
    # a real-data sweep (data.source cornell, no synthetic.json): the field's published figures beside it
    anchors = _md_table(md, "Reference: the field on Cornell (as published)")
    assert [(r["method"], r["image-wise %"], r["object-wise %"]) for r in anchors][-1] == \
        ("Kumra et al., GR-ConvNet", "97.7", "96.6")
    rows = {r["model.family"]: r for r in _md_table(md, "sweep")}
    assert rows["small"]["parameters"] == "0.68M" and rows["small"]["trainable parameters"] == "12.3k"
    assert rows["large"]["parameters"] == "61.1M" and rows["large"]["trainable parameters"] == "2M"
    assert rows["small"]["latency ms (batch 1)"] == "1.25" and rows["large"]["latency ms (batch 1)"] == "7.25"
    assert rows["small"]["wall time"] == "110.0 s"
    c = {r["model.family"]: r for r in _csv(out / "report.csv")}
    assert c["large"]["parameters"] == "61100000.0" and c["small"]["trainable_parameters"] == "12345.0"
    assert float(c["small"]["latency_batch1_forward_median_ms"]) == pytest.approx(1.25)
    assert float(c["small"]["wall_time_s_mean"]) == pytest.approx(110.0)

    # records written before these keys existed: no such columns, and None settings are no settings
    old = tmp_path / "old"
    for seed in (0, 1):
        fake_job(old, seed, {"seed": seed}, {"seed": seed, "family": None, "hypotheses": None}, 0.5)
    assert main([str(old), "--out", str(tmp_path / "old_out"), "--no-plots"]) == 0
    md = (tmp_path / "old_out" / "report.md").read_text()
    # no such column in any table (the prose under a real-data report names label-free rows)
    tables = "\n".join(ln for ln in md.splitlines() if ln.startswith("|"))
    for header in ("parameters", "latency", "top-5", "label-free"):
        assert header not in tables, header
    header = next(csv.reader(open(tmp_path / "old_out" / "report.csv")))
    assert not {"parameters", "latency_batch1_forward_median_ms", "val_acc_top5_mean"} & set(header)
    assert "family" not in R.find_jobs(old)[0].settings


def test_hydra_config_interpolations_are_resolved(tmp_path):
    """A job known only by its .hydra/config.yaml (it crashed before metrics.json) shows the paper's numbers,
    not ``${paper:...}``, and a key that cannot resolve outside Hydra is left out, not fatal."""
    from src import paper

    root = tmp_path / "sweep"
    fake_job(root, 0, {"seed": 0}, {"seed": 0, "max_epochs": 3}, 0.5)
    crashed = fake_job(root, 1, {"seed": 1}, {}, None, metrics_json=False)
    (crashed / ".hydra" / "config.yaml").write_text(
        "experiment_name: null\nseed: 1\ntrainer:\n  max_epochs: ${paper:max_epochs}\n"
        "data:\n  batch_size: ${paper:batch_size}\n  crop_center: gt\n  split: ${hydra:job.name}\n"
        "optimizer:\n  lr: ${paper:lr}\n")
    job = R.find_jobs(root)[1]
    assert job.status == "missing"
    assert job.settings["max_epochs"] == paper.MAX_EPOCHS and job.settings["batch_size"] == paper.BATCH_SIZE
    assert job.settings["lr"] == paper.LR and job.settings["crop_center"] == "gt"
    assert "split" not in job.settings
    R.write_report(root, tmp_path / "out", plots=False)
    md = (tmp_path / "out" / "report.md").read_text()
    assert "${" not in md and "Failed jobs (1 of 2)" in md


def test_weights_note_tells_random_image_backbones_from_nets_trained_from_scratch(tmp_path):
    """A random-weight AlexNet is a departure from the paper; GR-ConvNet without weights is how it is trained."""
    def note(jobs: dict) -> str:
        root = tmp_path / "_".join(jobs)
        for num, (backbone, pretrained) in enumerate(jobs.items()):
            fake_job(root, num, {"backbone": backbone}, {"backbone": backbone, "pretrained": pretrained}, 0.5)
        assert main([str(root), "--out", str(root / "out"), "--no-plots"]) == 0
        return (root / "out" / "report.md").read_text()

    md = note({"alexnet": False, "grconvnet": False, "unet": False})
    assert "**Random backbone weights** (`backbone.pretrained=false`) for alexnet in some jobs" in md
    assert "**Trained from scratch by design:** grconvnet, unet" in md
    md = note({"grconvnet": False, "vgg19_bn": True})
    assert "Random backbone weights" not in md and "**Trained from scratch by design:** grconvnet" in md
    md = note({"resnet50": True})
    assert "Random backbone weights" not in md and "from scratch" not in md
