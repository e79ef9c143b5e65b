"""src.data.synthetic.calibrate: the synthetic set's ranking of recipes against real Cornell's (issue #19),
from run folders; ranks and Spearman's correlation checked by hand."""

from __future__ import annotations

import json
import math

import pytest


def test_ranks_and_spearman_by_hand():
    from src.data.synthetic.calibrate import ranks, spearman

    assert ranks([0.2, 0.9, 0.5]).tolist() == [3.0, 1.0, 2.0]
    assert ranks([0.5, 0.9, 0.5]).tolist() == [2.5, 1.0, 2.5]           # a tie shares its mean rank
    assert spearman([1, 2, 3], [10, 20, 30]) == pytest.approx(1.0)
    assert spearman([1, 2, 3], [30, 20, 10]) == pytest.approx(-1.0)
    # ranks (3, 2, 1, 4) against (1, 2, 3, 4): 1 - 6 * (4 + 0 + 4 + 0) / (4 * 15) = 0.2
    assert spearman([0.2, 0.3, 0.4, 0.1], [0.4, 0.3, 0.2, 0.1]) == pytest.approx(0.2)
    assert math.isnan(spearman([1, 2], [1, 2]))


def _job(folder, detector: str, acc: float, status: str = "completed", metric: str = "val/acc_last5"):
    folder.mkdir(parents=True)
    (folder / ".hydra").mkdir()
    (folder / ".hydra" / "config.yaml").write_text(f"detector_name: {detector}\nseed: 0\n")
    (folder / ".hydra" / "overrides.yaml").write_text("[]\n")
    (folder / "metrics.json").write_text(json.dumps({"status": status, "metrics": {metric: acc}}))


def test_calibrate_pairs_recipes_averages_runs_and_checks_the_targets(tmp_path, capsys):
    from src.data.synthetic.calibrate import main

    syn, real = tmp_path / "syn", tmp_path / "real"
    _job(syn / "0", "unet", 0.60)
    _job(syn / "1", "cornell_quick", 0.70)
    _job(syn / "2", "regressor", 0.10)
    _job(syn / "3", "only_here", 0.5)
    _job(real / "0", "cornell_quick", 0.80)
    _job(real / "1", "cornell_quick", 0.84)            # two folds: mean 0.82
    _job(real / "2", "unet", 0.67)
    _job(real / "3", "regressor", 0.0)
    _job(real / "4", "regressor", 0.9, status="failed")  # not counted
    assert main(["--synthetic", str(syn), "--real", str(real)]) == 0
    out = capsys.readouterr().out
    assert "| cornell_quick | 0.700 (1 runs) | 0.820 (2 runs) | -12.0 | 1 | 1 |" in out
    assert "| unet | 0.600 (1 runs) | 0.670 (1 runs) | -7.0 | 2 | 2 |" in out
    assert "| regressor | 0.100 (1 runs) | 0.000 (1 runs) | +10.0 | 3 | 3 |" in out
    assert "Spearman's rank correlation: 1.000; same ranking: yes; every recipe within 10 points: no" in out
    assert "Not paired (only on the synthetic side): only_here" in out


def test_calibrate_needs_two_shared_recipes(tmp_path, capsys):
    from src.data.synthetic.calibrate import main

    _job(tmp_path / "syn" / "0", "unet", 0.6)
    _job(tmp_path / "real" / "0", "unet", 0.6)
    with pytest.raises(SystemExit) as info:
        main(["--synthetic", str(tmp_path / "syn"), "--real", str(tmp_path / "real")])
    assert info.value.code == 2
    assert "calibration needs at least two recipes" in capsys.readouterr().err


def test_runs_gathered_by_links_are_found_once(tmp_path, capsys):
    """A real side assembled from several sweeps as a folder of links to their job folders: each link is
    followed, a second link to the same job counts once, and a link loop ends the walk."""
    from src.data.synthetic.calibrate import main

    syn, sweeps, real = tmp_path / "syn", tmp_path / "sweeps", tmp_path / "real"
    _job(syn / "0", "unet", 0.60)
    _job(syn / "1", "cornell_quick", 0.70)
    _job(sweeps / "a" / "0", "cornell_quick", 0.80)
    _job(sweeps / "a" / "1", "cornell_quick", 0.90)
    _job(sweeps / "b" / "0", "unet", 0.50)
    real.mkdir()
    (real / "quick").symlink_to(sweeps / "a", target_is_directory=True)        # a whole sweep
    (real / "unet0").symlink_to(sweeps / "b" / "0", target_is_directory=True)  # one job
    (real / "again").symlink_to(sweeps / "b" / "0", target_is_directory=True)  # the same job again
    (real / "loop").mkdir()
    (real / "loop" / "up").symlink_to(real, target_is_directory=True)         # a loop back to the top
    assert main(["--synthetic", str(syn), "--real", str(real)]) == 0
    out = capsys.readouterr().out
    assert "| cornell_quick | 0.700 (1 runs) | 0.850 (2 runs) | -15.0 | 1 | 1 |" in out
    assert "| unet | 0.600 (1 runs) | 0.500 (1 runs) | +10.0 | 2 | 2 |" in out


def _evaluation(folder, run, acc: float, n: int = 885, split: str = "all"):
    """A ``src.evaluate`` output of ``run``'s last checkpoint (the keys calibrate reads)."""
    folder.mkdir(parents=True)
    (folder / "metrics.json").write_text(json.dumps({
        "checkpoint": str(run / "checkpoints" / "last.ckpt"), "split": split, "n_images": n, "accuracy": acc,
        "data": {"source": "synthetic", "root": "/sets/synthetic-1-885", "split": "sequential"}}))


def test_held_out_evaluations_replace_the_synthetic_validation(tmp_path, capsys):
    """The synthetic side read from evaluations of the runs' checkpoints (their recipe from the run), the real
    side by its last-epoch val/acc; two evaluations of one recipe are averaged."""
    from src.data.synthetic.calibrate import main

    syn, real, evals = tmp_path / "syn", tmp_path / "real", tmp_path / "evals"
    _job(syn / "0", "unet", 0.40)                      # their own val/acc_last5: not read
    _job(syn / "1", "cornell_quick", 0.70)
    _job(syn / "2", "cornell_quick", 0.72)
    _evaluation(evals / "unet", syn / "0", 0.55)
    _evaluation(evals / "quick_a", syn / "1", 0.84)
    _evaluation(evals / "quick_b", syn / "2", 0.86)   # mean 0.85
    _job(real / "0", "cornell_quick", 0.87, metric="val/acc")    # the last epoch's, what a last checkpoint scores
    _job(real / "1", "unet", 0.60, metric="val/acc")
    assert main(["--held-out", str(evals), "--real", str(real)]) == 0
    out = capsys.readouterr().out
    assert "| recipe | synthetic held-out accuracy (885 images, split=all) | real val/acc |" in out
    assert "| cornell_quick | 0.850 (2 runs) | 0.870 (1 runs) | -2.0 | 1 | 1 |" in out
    assert "| unet | 0.550 (1 runs) | 0.600 (1 runs) | -5.0 | 2 | 2 |" in out
    assert "every recipe within 10 points: yes" in out


def test_held_out_evaluations_of_different_sets_or_without_their_run_are_refused(tmp_path, capsys):
    from src.data.synthetic.calibrate import main

    syn, real, evals = tmp_path / "syn", tmp_path / "real", tmp_path / "evals"
    _job(syn / "0", "unet", 0.4)
    _job(syn / "1", "cornell_quick", 0.7)
    _job(real / "0", "unet", 0.6)
    _job(real / "1", "cornell_quick", 0.8)
    _evaluation(evals / "a", syn / "0", 0.5)
    _evaluation(evals / "b", syn / "1", 0.8, n=89, split="val")
    with pytest.raises(SystemExit) as info:
        main(["--held-out", str(evals), "--real", str(real)])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "score different sets" in err and str(evals / "b" / "metrics.json") in err and "89 images" in err
    _evaluation(evals / "c", tmp_path / "gone", 0.5)
    (evals / "b" / "metrics.json").unlink()
    with pytest.raises(SystemExit):
        main(["--held-out", str(evals), "--real", str(real)])
    assert f"{evals / 'c' / 'metrics.json'}: the run of its checkpoint" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:     # one side's source, not both, not neither
        main(["--real", str(real)])
    assert info.value.code == 2 and "give one of --synthetic DIR" in capsys.readouterr().err
