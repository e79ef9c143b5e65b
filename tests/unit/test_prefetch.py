"""Training batches made ahead in a thread (src.data.prefetch): the same batches, errors where the plain loader
raises them, and no thread left behind by a consumer that stops early."""

from __future__ import annotations

import gc
import itertools
import time

import pytest
import torch

from src import cpu
from src.data.datamodule import DataConfigError, GraspDataModule
from src.data.prefetch import PrefetchIterator, PrefetchLoader


def _ended(it: PrefetchIterator, within: float = 3.0) -> bool:
    deadline = time.monotonic() + within
    while it.alive and time.monotonic() < deadline:
        time.sleep(0.01)
    return not it.alive


def test_the_items_come_in_order_and_the_thread_ends_with_them():
    it = PrefetchIterator(iter(range(7)), depth=2)
    assert list(it) == list(range(7))
    assert _ended(it)
    assert next(it, "end") == "end"               # exhausted for good


def test_an_error_making_a_batch_is_raised_in_the_consumer_after_the_batches_before_it():
    def source():
        yield 1
        yield 2
        raise FileNotFoundError("sample pcd0123: pcd0123r.png is missing")

    it = PrefetchIterator(source(), depth=2)
    assert next(it) == 1 and next(it) == 2
    with pytest.raises(FileNotFoundError, match="pcd0123r.png is missing"):
        next(it)
    assert _ended(it)


def test_a_consumer_that_stops_early_stops_the_thread():
    made = []

    def endless():
        for k in itertools.count():
            made.append(k)
            yield k

    it = PrefetchIterator(endless(), depth=2)
    assert [next(it) for _ in range(3)] == [0, 1, 2]
    it.close()
    assert _ended(it)
    # at most the depth plus the one being made when it was stopped, beyond what was read
    assert len(made) <= 3 + 2 + 1
    dropped = PrefetchIterator(endless(), depth=2)
    next(dropped)
    thread = dropped._thread
    del dropped                                   # an epoch's iterator the loop lets go of
    gc.collect()
    thread.join(timeout=3.0)
    assert not thread.is_alive()


def test_a_bad_depth_is_refused():
    with pytest.raises(ValueError, match="prefetch depth must be >= 1"):
        PrefetchIterator(iter([]), depth=0)


def test_the_training_loader_gives_the_plain_loaders_batches(synth_root):
    def loader(prefetch):
        dm = GraspDataModule(root=str(synth_root), batch_size=4, batches_per_epoch=3, seed=3, prefetch=prefetch,
                             view={"input_size": 48, "crop_size": 300, "crop_center": "image", "depth": "blue"})
        dm.setup("fit")
        return dm.train_dataloader()

    ahead, plain = loader(2), loader(0)
    assert isinstance(ahead, PrefetchLoader) and ahead.prefetch == 2 and len(ahead) == len(plain) == 3
    assert isinstance(iter(ahead), PrefetchIterator) and not isinstance(iter(plain), PrefetchIterator)
    for epoch in range(2):                       # a new iterator each epoch, the sampler's next draws
        got, want = list(ahead), list(plain)
        assert len(got) == len(want) == 3
        for a, b in zip(got, want):
            assert a.keys() == b.keys()
            for key in a:
                if torch.is_tensor(a[key]):
                    torch.testing.assert_close(a[key], b[key], rtol=0, atol=0, equal_nan=True)


@pytest.mark.parametrize("bad", [-1, "two", True, 1.5])
def test_a_bad_prefetch_is_refused_naming_the_key(synth_root, bad):
    with pytest.raises(DataConfigError, match=r"data.prefetch must be auto or a count >= 0 .*got"):
        GraspDataModule(root=str(synth_root), prefetch=bad)


@pytest.mark.parametrize("flags, want", [({"avx2", "fma"}, 2), ({"avx2", "avx512f", "avx512_bf16"}, 0),
                                         (set(), 2)])
def test_auto_prefetch_follows_what_the_cpu_reports(synth_root, monkeypatch, flags, want):
    # the thread helped on an AVX2-only Zen 2 and slowed an AVX-512 Zen 5 (src.cpu.PREFETCH_AHEAD's comment);
    # counts pass through whatever the CPU
    monkeypatch.setattr(cpu, "cpu_flags", lambda: frozenset(flags))
    assert GraspDataModule(root=str(synth_root), prefetch="auto").prefetch == want
    assert GraspDataModule(root=str(synth_root), prefetch=" AUTO ").prefetch == want
    assert GraspDataModule(root=str(synth_root), prefetch=3).prefetch == 3
    assert GraspDataModule(root=str(synth_root), prefetch="1").prefetch == 1
