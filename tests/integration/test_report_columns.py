"""Sweep reports' optional columns, from hand-made job records: top-k and label-free columns, the GT-centred
protocol of label-free jobs, assignment gains, model families and old records, resolved interpolations, the
weights note."""

from __future__ import annotations

import csv

import pytest

from helpers import fake_job, read_csv_rows
from src import report as R
from src.report.__main__ import main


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

    csv_rows = {r["output_norm"]: r for r in read_csv_rows(out / "report.csv")}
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
    c = {r["model.family"]: r for r in read_csv_rows(out / "report.csv")}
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


def test_a_row_without_axes_is_named_by_the_recipe_its_jobs_share(tmp_path):
    """``experiment=cornell_quick detector=unet data.fold=0,1``: the folds are replicates, so the group has no
    axis, and its one row is the unet recipe's, not the experiment's; jobs of no recipe keep the group's name."""
    root = tmp_path / "unet"
    for fold in (0, 1):
        fake_job(root, fold, {"experiment": "cornell_quick", "detector": "unet", "data.fold": fold},
                 {"experiment": "cornell_quick", "detector": "unet", "fold": fold, "folds": 5}, 0.5 + 0.1 * fold)
    plain = tmp_path / "plain"
    fake_job(plain, 0, {"experiment": "paper", "seed": 0}, {"experiment": "paper", "seed": 0}, 0.4)
    for folder, group, label in ((root, "cornell_quick", "unet"), (plain, "paper", "paper")):
        out = tmp_path / f"out_{group}"
        assert main([str(folder), "--out", str(out), "--no-plots"]) == 0
        rows = _md_table((out / "report.md").read_text(), group)
        assert [r["configuration"] for r in rows] == [label]
    # with an axis (the split), the rows are named by it and the recipe goes into the group's title
    split = tmp_path / "split"
    for num, sp in enumerate(("image", "object")):
        fake_job(split, num, {"experiment": "cornell_quick", "detector": "unet", "data.split": sp},
                 {"experiment": "cornell_quick", "detector": "unet", "split": sp}, 0.5)
    assert main([str(split), "--out", str(tmp_path / "out_split"), "--no-plots"]) == 0
    rows = _md_table((tmp_path / "out_split" / "report.md").read_text(), "cornell_quick, recipe unet")
    assert [r["data.split"] for r in rows] == ["image", "object"]
