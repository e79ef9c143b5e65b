"""Train / validation / test splits: the paper's sequential split, image and object splits, k-fold."""

from __future__ import annotations

import numpy as np
import pytest

from src.data.splits import SplitError, make_split


def _parts(s):
    return s.train, s.val, s.test


def _assert_partition(s, n):
    train, val, test = (set(p.tolist()) for p in _parts(s))
    assert not (train & val) and not (train & test) and not (val & test)
    assert train | val | test == set(range(n))
    for p in _parts(s):
        assert np.all(np.diff(p) > 0), "each part is sorted and without duplicates"


# --------------------------------------------------------------------------
# sequential (the paper's)
# --------------------------------------------------------------------------

def test_sequential_885_is_contiguous_with_ceil_val():
    # 10 % of 885 is 88.5; the validation part takes whole samples from the end until it
    # holds at least that many: ceil(88.5) = 89 -> ids 796..884, the first 796 train
    s = make_split(885, "sequential", val_fraction=0.1)
    assert s.train.tolist() == list(range(796))
    assert s.val.tolist() == list(range(796, 885))
    assert len(s.test) == 0


@pytest.mark.parametrize("n, frac, n_val", [(100, 0.1, 10), (30, 0.1, 3), (32, 0.1, 4), (10, 0.25, 3), (7, 0.5, 4)])
def test_sequential_val_size_is_ceil_of_fraction(n, frac, n_val):
    # by hand: 10, 3 (0.1 * 30 = 3.0000000000000004 in floats must not give 4), ceil(3.2) = 4,
    # ceil(2.5) = 3, ceil(3.5) = 4
    s = make_split(n, "sequential", val_fraction=frac)
    assert s.val.tolist() == list(range(n - n_val, n))
    assert s.train.tolist() == list(range(n - n_val))


def test_sequential_with_test_part():
    # test: ceil(88.5) = 89 from the end (796..884); val: ceil(88.5) = 89 before it (707..795)
    s = make_split(885, "sequential", val_fraction=0.1, test_fraction=0.1)
    assert s.test.tolist() == list(range(796, 885))
    assert s.val.tolist() == list(range(707, 796))
    assert s.train.tolist() == list(range(707))


def test_sequential_no_validation():
    s = make_split(10, "sequential", val_fraction=0.0)
    assert s.train.tolist() == list(range(10)) and len(s.val) == 0


def test_datamodule_sequential_split_follows_sorted_ids(tiny_dm):
    # 32 images (ids 100..131), val 10 %: ceil(3.2) = 4 images, the last ids
    assert tiny_dm.stores["train"].names == [f"pcd{i:04d}" for i in range(100, 128)]
    assert tiny_dm.stores["val"].names == [f"pcd{i:04d}" for i in range(128, 132)]
    assert "test" not in tiny_dm.stores


# --------------------------------------------------------------------------
# k-fold
# --------------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["sequential", "image"])
@pytest.mark.parametrize("n, folds", [(885, 5), (10, 3), (23, 4)])
def test_kfold_covers_every_image_once(kind, n, folds):
    vals = []
    for f in range(folds):
        s = make_split(n, kind, folds=folds, fold=f, seed=3)
        _assert_partition(s, n)
        assert len(s.test) == 0
        vals.append(set(s.val.tolist()))
    for a in range(folds):
        for b in range(a + 1, folds):
            assert not (vals[a] & vals[b]), "folds are disjoint"
    assert set().union(*vals) == set(range(n)), "every image is validated in exactly one fold"
    sizes = sorted(len(v) for v in vals)
    assert sizes[-1] - sizes[0] <= 1, f"near-equal folds, got {sizes}"


def test_kfold_sequential_blocks_by_hand():
    # 885 / 5 = 177 per fold, contiguous
    for f in range(5):
        assert make_split(885, "sequential", folds=5, fold=f).val.tolist() == list(range(177 * f, 177 * (f + 1)))
    # 10 in 3 folds: bounds 3.33 and 6.67; a block ends with the unit that reaches its bound
    assert [make_split(10, "sequential", folds=3, fold=f).val.tolist() for f in range(3)] == \
        [[0, 1, 2, 3], [4, 5, 6], [7, 8, 9]]


def test_object_kfold_with_an_object_larger_than_a_fold_leaves_no_fold_empty():
    # three images, objects 1, 2, 2: seed 0 orders the objects [1], [2, 2] (checked below); 2 folds of 1.5
    # images each. The block ending with the unit that reaches 1.5 is both objects, which left fold 1 empty and
    # fold 0 nothing to train on; each block now keeps one object
    objects = [1, 2, 2]
    assert make_split(3, "object", folds=2, fold=0, object_ids=objects, seed=0).val.tolist() == [0]
    assert make_split(3, "object", folds=2, fold=1, object_ids=objects, seed=0).val.tolist() == [1, 2]
    # one object of 100 images beside four of one: 5 folds, each validating one object, every image once
    objects = [0] * 100 + [1, 2, 3, 4]
    vals = [make_split(104, "object", folds=5, fold=f, object_ids=objects, seed=s).val.tolist()
            for s in range(4) for f in range(5)]
    for s in range(4):
        fold_vals = vals[5 * s:5 * s + 5]
        assert sorted(len(v) for v in fold_vals) == [1, 1, 1, 1, 100]
        assert sorted(i for v in fold_vals for i in v) == list(range(104))


@pytest.mark.parametrize("seed", range(6))
def test_kfold_blocks_without_an_empty_one_are_as_drawn_before(seed):
    # the clamp that keeps a block from being empty changes no split that had none: the blocks by the plain
    # rule (each ends with the unit whose running count first reaches its share), computed here on the same
    # seeded order of objects as src.data.splits draws it
    objects = _objects(n=120, seed=seed)
    rng = np.random.default_rng(seed)
    keys = list(dict.fromkeys(objects))
    order = [keys[k] for k in rng.permutation(len(keys))]
    sizes = [objects.count(o) for o in order]
    running = np.cumsum(sizes)
    shares = [120 * k / 5 for k in range(1, 5)]
    ends = [int(np.argmax(running >= t - 1e-9)) + 1 for t in shares]
    blocks = [order[a:b] for a, b in zip([0, *ends], [*ends, len(order)])]
    assert all(blocks)
    for f in range(5):
        val = make_split(120, "object", folds=5, fold=f, object_ids=objects, seed=seed).val.tolist()
        assert val == sorted(i for i, o in enumerate(objects) if o in blocks[f])


@pytest.mark.parametrize("kind", ["sequential", "image", "object"])
def test_test_part_is_the_same_for_every_fold(kind):
    n, folds = 60, 4
    objects = [i // 3 for i in range(n)] if kind == "object" else None
    splits = [make_split(n, kind, val_fraction=0.1, test_fraction=0.2, folds=folds, fold=f,
                         object_ids=objects, seed=5) for f in range(folds)]
    test = splits[0].test.tolist()
    assert len(test) >= 12                     # at least 20 % of 60
    vals = set()
    for s in splits:
        _assert_partition(s, n)
        assert s.test.tolist() == test
        assert not vals & set(s.val.tolist())
        vals |= set(s.val.tolist())
    assert vals == set(range(n)) - set(test), "the folds partition everything but the test part"


# --------------------------------------------------------------------------
# image split
# --------------------------------------------------------------------------

def test_image_split_reproducible_per_seed_and_differs_across_seeds():
    a, b = make_split(100, "image", 0.2, seed=1), make_split(100, "image", 0.2, seed=1)
    c = make_split(100, "image", 0.2, seed=2)
    assert a.val.tolist() == b.val.tolist() and a.train.tolist() == b.train.tolist()
    assert a.val.tolist() != c.val.tolist()
    for s in (a, c):
        _assert_partition(s, 100)
        assert len(s.val) == 20
    assert a.val.tolist() != list(range(80, 100)), "shuffled, not the sequential tail"


# --------------------------------------------------------------------------
# object split
# --------------------------------------------------------------------------

def _objects(n=60, seed=0):
    rng = np.random.default_rng(seed)
    sizes = rng.integers(1, 7, size=n)             # 1 to 6 views per object, like Cornell
    ids = np.repeat(np.arange(n), sizes)[:n]
    return [f"obj{int(o)}" for o in ids]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_object_split_keeps_objects_on_one_side(seed):
    objects = _objects(seed=seed)
    n = len(objects)
    s = make_split(n, "object", val_fraction=0.2, test_fraction=0.1, object_ids=objects, seed=seed)
    _assert_partition(s, n)
    sides = [{objects[i] for i in p} for p in _parts(s)]
    assert not (sides[0] & sides[1]) and not (sides[0] & sides[2]) and not (sides[1] & sides[2])
    assert len(s.val) >= 0.2 * n and len(s.test) >= 0.1 * n


def test_object_kfold_keeps_objects_whole():
    objects = _objects(seed=4)
    n = len(objects)
    seen = []
    for f in range(3):
        s = make_split(n, "object", folds=3, fold=f, object_ids=objects, seed=4)
        _assert_partition(s, n)
        assert not {objects[i] for i in s.train} & {objects[i] for i in s.val}
        seen += s.val.tolist()
    assert sorted(seen) == list(range(n))


def test_object_split_on_the_synthetic_set(synth_root):
    from src.data.datamodule import GraspDataModule

    dm = GraspDataModule(root=str(synth_root), split="object", val_fraction=0.25, seed=1, view={"input_size": 32})
    dm.setup()
    src = dm.source
    obj = {src.names[i]: src.object_id(i) for i in range(len(src))}
    train = {obj[n] for n in dm.stores["train"].names}
    val = {obj[n] for n in dm.stores["val"].names}
    assert train and val and not train & val
    assert len(dm.stores["val"]) >= 8


def test_split_seed_holds_the_folds_while_the_seed_varies(synth_root):
    # seed= draws both the split and the training order; data.split_seed fixes the split alone, so seeds 0, 1
    # and 2 train on the same fold (the folds of make_split(seed=0), computed independently here)
    from src.data.datamodule import GraspDataModule

    def module(seed, split_seed=None):
        dm = GraspDataModule(root=str(synth_root), split="image", folds=4, fold=1, seed=seed, split_seed=split_seed,
                             batch_size=4, batches_per_epoch=2, view={"input_size": 32})
        dm.setup()
        return dm

    n = len(module(0).source)
    want = [f"pcd{100 + i:04d}" for i in make_split(n, "image", folds=4, fold=1, seed=0).val]
    base, fixed, free = module(0), module(1, split_seed=0), module(1)
    assert base.stores["val"].names == want == fixed.stores["val"].names
    assert free.stores["val"].names != want, "with split_seed null the split follows seed="
    # the training order still follows seed=: epoch 0's draws differ between seeds 0 and 1 on the one split
    assert not np.array_equal(base.train_draws().draws(0), fixed.train_draws().draws(0))
    assert np.array_equal(fixed.train_draws().draws(0), free.train_draws().draws(0))


def test_evaluation_compares_the_split_seed_not_the_seed():
    from src.evaluate import data_differences

    run = {"seed": 1, "data": {"split": "image", "split_seed": 0}}
    assert data_differences(run, {"split": "image", "split_seed": None}, seed=0) == []
    assert data_differences(run, {"split": "image", "split_seed": 0}, seed=3) == []
    (diff,) = data_differences(run, {"split": "image", "split_seed": None}, seed=1)
    assert "split seed 1 (training: 0" in diff and "data.split_seed" in diff
    # a record from before split_seed: its seed drew the split
    old = {"seed": 2, "data": {"split": "object"}}
    assert data_differences(old, {"split": "object", "split_seed": 2}, seed=0) == []
    assert len(data_differences(old, {"split": "object", "split_seed": None}, seed=0)) == 1
    # the sequential split draws nothing
    seq = {"seed": 2, "data": {"split": "sequential", "split_seed": 5}}
    assert data_differences(seq, {"split": "sequential", "split_seed": None}, seed=0) == []


# --------------------------------------------------------------------------
# errors
# --------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, words", [
    (dict(val_fraction=1.0), ["val_fraction"]),
    (dict(val_fraction=-0.1), ["val_fraction"]),
    (dict(test_fraction=1.2), ["test_fraction"]),
    (dict(val_fraction=0.5, test_fraction=0.5), ["val_fraction", "test_fraction"]),
    (dict(folds=0), ["data.fold"]),
    (dict(folds=3, fold=3), ["data.fold", "0..2"]),
    (dict(folds=3, fold=-1), ["data.fold"]),
    (dict(kind="bogus"), ["bogus", "sequential", "image", "object"]),
    (dict(kind="object"), ["z.txt", "data.split=image"]),
    (dict(kind="object", object_ids=[0, 1, None, 2, 3, 4, 5, 6, 7, 8]), ["z.txt"]),
    (dict(folds=20), ["20 folds"]),
])
def test_bad_settings_raise_split_error(kwargs, words):
    kind = kwargs.pop("kind", "sequential")
    with pytest.raises(SplitError) as info:
        make_split(10, kind, **kwargs)
    for w in words:
        assert w in str(info.value)
    assert isinstance(info.value, ValueError)


def test_empty_set_raises():
    with pytest.raises(SplitError, match="empty"):
        make_split(0)
