"""Several processes through Lightning's DDP, on this machine's CPU: the rectangle metric counts every
process's images, and a run writes one record and one summary line however many processes it has."""

from __future__ import annotations

import json
import os
import socket
import sys

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from helpers import compose_cfg, run_cli, tiny_dense_overrides

pytestmark = pytest.mark.skipif(not dist.is_available() or sys.platform == "win32",
                                reason="needs torch.distributed with gloo")

GT = [40.0, 30.0, 0.0, 20.0, 8.0]
HIT, MISS = GT, [10.0, 10.0, 1.2, 20.0, 8.0]          # the same rectangle / another place and angle
#: rank -> its images' predictions: rank 0 alone scores 1/2, rank 1 alone 2/3; all five together 3/5
SHARES = {0: [HIT, MISS], 1: [HIT, HIT, MISS]}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _worker(rank: int, world: int, port: int, out: str) -> None:
    from src.metrics import RectangleAccuracy

    dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port}", rank=rank, world_size=world)
    try:
        metric = RectangleAccuracy()
        preds = torch.tensor(SHARES[rank])
        metric.update(preds, torch.tensor([GT] * len(preds))[:, None])
        value = float(metric.compute())
        with open(os.path.join(out, f"rank{rank}.json"), "w") as fh:
            json.dump({"acc": value, "local": [int(metric.correct), int(metric.total)]}, fh)
    finally:
        dist.destroy_process_group()


def test_rectangle_accuracy_sums_its_counts_over_processes(tmp_path):
    from src.metrics import RectangleAccuracy

    single = RectangleAccuracy()
    single.update(torch.tensor(SHARES[0] + SHARES[1]), torch.tensor([GT] * 5)[:, None])
    assert float(single.compute()) == pytest.approx(3 / 5)
    # forked, not spawned: the workers need nothing a fresh interpreter gives, and spawning them pays the
    # imports of torch twice over (a training under DDP, below, is a real launch). Their tensors (a few
    # elements) stay far below the size at which torch enters its OpenMP threads, which a fork does not copy
    mp.start_processes(_worker, args=(2, _free_port(), str(tmp_path)), nprocs=2, join=True, start_method="fork")
    for rank in (0, 1):
        got = json.loads((tmp_path / f"rank{rank}.json").read_text())
        assert got["acc"] == pytest.approx(3 / 5), rank         # not 1/2 or 2/3: the counts were summed


def test_a_ddp_run_on_two_cpu_processes_writes_one_record(synth_root, tmp_path):
    """`trainer=ddp` with two CPU processes: each process trains its half of the epoch's batches, and
    rank 0 alone scores, times and records the run."""
    run_dir = tmp_path / "ddp"
    res = run_cli([*tiny_dense_overrides(synth_root, "ggcnn"), "depth=only1",
                   "view.input_size=48", "data.batch_size=4", "data.batches_per_epoch=4",
                   "trainer=ddp", "trainer.accelerator=cpu", "trainer.devices=2", "trainer.precision=32-true",
                   "trainer.sync_batchnorm=false", "trainer.enable_progress_bar=false", "record_latency=false",
                   f"hydra.run.dir={run_dir}"], timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    out = res.stdout + res.stderr
    assert out.count("| logs: ") == 1, out[-3000:]                 # the summary line, once
    rec = json.loads((run_dir / "metrics.json").read_text())
    assert rec["status"] == "completed" and rec["epochs"] == 1 and len(rec["history"]) == 1
    assert 0.0 <= rec["metrics"]["val/acc"] <= 1.0 and "val_labelfree/acc" in rec["metrics"]   # scored by rank 0
    assert not list(run_dir.glob("metrics.attempt-*.json"))
    last = torch.load(run_dir / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
    assert last["global_step"] == 2          # 4 batches in the epoch, 2 per process (one process: 4)


@pytest.mark.parametrize("outcome", ["completed", "failed", "interrupted"])
def test_only_rank_zero_writes_the_record(outcome, tmp_path, monkeypatch):
    """A DDP process other than rank 0 never writes ``metrics.json``, whether its rank is known from the
    launcher's environment (before any Trainer) or from the Trainer; what went wrong in it goes to
    ``metrics.rank<N>.json``. Rank 0 writes ``metrics.json`` as a single process does."""
    import src.train as T
    from src.runlock import RANK_VARIABLES

    def fake_fit(cfg, run_dir, progress):
        progress.training = True
        if outcome == "failed":
            raise RuntimeError("a collective timed out")
        if outcome == "interrupted":
            raise KeyboardInterrupt
        return {"metrics": {"val/acc": 0.5}}

    monkeypatch.setattr(T, "_fit", fake_fit)
    for rank_env in ({"LOCAL_RANK": "1"}, {"NODE_RANK": "2"}, {}):
        for name in RANK_VARIABLES:
            monkeypatch.delenv(name, raising=False)
        for name, value in rank_env.items():
            monkeypatch.setenv(name, value)
        rank = int(next(iter(rank_env.values()), 0))
        run = tmp_path / f"rank{rank}"
        cfg = compose_cfg(["trainer.max_epochs=1"], run_dir=run)
        if outcome == "interrupted":
            with pytest.raises(T.RunInterrupted) as info:
                T.train(cfg)
            assert info.value.record == run / ("metrics.json" if rank == 0 else f"metrics.rank{rank}.json")
        elif outcome == "failed":
            with pytest.raises(RuntimeError):
                T.train(cfg)
        else:
            assert T.train(cfg)["status"] == "completed"
        written = sorted(p.name for p in run.glob("metrics*.json"))
        if rank == 0:
            assert written == ["metrics.json"], written
            assert json.loads((run / "metrics.json").read_text())["status"] == outcome
        elif outcome == "completed":
            assert written == [], written
        else:
            assert written == [f"metrics.rank{rank}.json"], written
            assert json.loads((run / written[0]).read_text())["status"] == outcome
