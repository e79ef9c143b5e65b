"""Sweep reports: numbers equal to the jobs' metrics.json, failures listed, plots drawn, never half written."""

from __future__ import annotations

import importlib.util
import json
import logging
import math
import statistics
from pathlib import Path

import pytest

from helpers import fake_job, read_csv_rows, run_cli, tiny_overrides
from src import report as R
from src.report import render
from src.report.__main__ import main

HAS_MPL = importlib.util.find_spec("matplotlib") is not None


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
    res = run_cli(["experiment=improved", *_sweep_args(synth_root, sweep_dir, "model.output_norm=true,false",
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
    rows = read_csv_rows(tmp_path / "out" / "report.csv")
    assert rows == read_csv_rows(sweep / "report.csv")
    assert len(rows) == 2
    assert [r["model.output_norm"] for r in rows] == ["true", "false"]     # a column per swept key, as swept
    for row in rows:
        norm = row["model.output_norm"] == "true"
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
    gains = read_csv_rows(sweep / "gains.csv")
    assert [g["gain"] for g in gains] == ["output normalisation (true − false)"]
    by = {(r["config"]["output_norm"], r["config"]["seed"]): r["metrics"]["val/acc"] for r in records}
    diffs = [100 * (by[(True, s)] - by[(False, s)]) for s in (0, 1)]
    assert float(gains[0]["gain_pp_mean"]) == pytest.approx(statistics.fmean(diffs), abs=1e-9)
    assert gains[0]["paired"] == "True" and gains[0]["n"] == "2"

    md = (sweep / "report.md").read_text()
    assert "## improved" in md and "| model.output_norm | crop protocol | n |" in md
    assert "Sweep command:" in md and "experiment=improved" in md and "model.output_norm=true,false" in md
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
    res = run_cli(["experiment=paper", *_sweep_args(synth_root, sweep_dir, "view.crop_size=300,0", "seed=0")],
                  multirun=True, timeout=240)
    # every job ran and the report is written; then the failure sets the exit status (tests/integration/test_sweep_faults.py)
    assert res.returncode == 1, res.stderr[-3000:]
    assert res.stderr.strip().splitlines()[-1].startswith("1 of 2 jobs failed")
    statuses = sorted(r["status"] for r in _metrics(sweep_dir))
    assert statuses == ["completed", "failed"]
    md = (sweep_dir / "report.md").read_text()
    assert "Failed jobs (1 of 2)" in md
    assert "view.crop_size must be a positive integer" in md and "view.crop_size=0" in md
    rows = {r["view.crop_size"]: r for r in read_csv_rows(sweep_dir / "report.csv")}
    assert rows["0"]["status"] == "0/1 ok, 1 failed" and rows["0"]["val_acc_mean"] == ""
    assert rows["300"]["status"] == "1/1 ok" and rows["300"]["val_acc_mean"] != ""


# --------------------------------------------------------------------------- fabricated sweeps (fast)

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
    rows = read_csv_rows(out / "report.csv")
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

    gains = {g["gain"]: g for g in read_csv_rows(out / "gains.csv")}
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
                fake_job(root, num, {"experiment": "paper_backbones", "backbone": backbone, "view.crop_center": crop,
                                     "seed": seed},
                         {"experiment": "paper_backbones", "backbone": backbone, "crop_center": crop, "seed": seed},
                         acc - (0.1 if crop == "image" else 0) + 0.01 * seed, test_acc=acc - 0.02)
                num += 1
    out = R.write_report(root, tmp_path / "out")
    rows = read_csv_rows(tmp_path / "out" / "report.csv")
    assert [(r["backbone"], r["view.crop_center"]) for r in rows] == [
        (b, c) for b in ("alexnet", "vgg19_bn", "resnet50") for c in ("gt", "image")]
    by = {(r["backbone"], r["crop_center"]): r for r in rows}
    assert by[("resnet50", "image")]["paper_mean"] == "0.546"
    assert by[("resnet50", "image")]["crop_protocol"] == R.CROP_LABELS["image"]
    assert float(by[("vgg19_bn", "gt")]["test_acc_mean"]) == pytest.approx(0.78)
    md = out.read_text()
    assert "test mean %" in md and "paper mean %" in md
    assert R.CROP_LABELS["image"] in md and R.CROP_LABELS["gt"] in md
    gains = {(g["gain"], g["stratum"]): g for g in read_csv_rows(tmp_path / "out" / "gains.csv")}
    assert float(gains[("AlexNet − ResNet50", "view.crop_center=gt")]["gain_pp_mean"]) == pytest.approx(24.0)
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
