"""Synthetic sets on disk: atomic generation (a killed run leaves nothing that looks complete), folders that are
not ours left alone, sets of other parameters replaced only when asked, the shape table, the registered
sources (generated on first use), the generator's command line and its refusals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from src.data import synthetic as S
from src.data.cornell import discover
from src.data.registry import build_source
from src.data.sources import CornellSource, JacquardSource, SourceError
from src.data.synthetic import dataset as synthetic_dataset


def test_folder_without_metadata_is_not_complete_and_not_overwritten(tmp_path):
    out = tmp_path / "set"
    S.generate(out, images=2, seed=0, progress=False)
    assert S.is_complete(out, 2, 0) and not S.is_complete(out, 3, 0) and not S.is_complete(out, 2, 1)
    (out / S.METADATA).unlink()
    assert not S.is_complete(out, 2, 0)
    with pytest.raises(S.SyntheticError, match="refusing to overwrite"):
        S.ensure_synthetic(out, 2, 0, progress=False)
    assert (out / "01" / "pcd0101r.png").is_file()          # untouched


def test_refuses_foreign_folder_but_takes_empty_one(tmp_path):
    foreign = tmp_path / "cornell"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("real data\n")
    with pytest.raises(S.SyntheticError):
        S.generate(foreign, images=1, seed=0, progress=False)
    assert S.main(["--out", str(foreign), "--images", "1", "--no-progress"]) == 2
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]
    empty = tmp_path / "empty"
    empty.mkdir()
    S.generate(empty, images=1, seed=0, progress=False)
    assert S.is_complete(empty, 1, 0)


@pytest.mark.slow      # over 0.8 s alone (docs/tests.md)
def test_a_synthetic_set_of_other_parameters_is_replaced_only_when_asked(tmp_path):
    # issue #21: `--out <an existing set> --images 4` used to delete the set in it and exit 0; a set of
    # other parameters may be one a user works with, so replacing it takes --force (replace=True) now
    out = tmp_path / "set"
    S.generate(out, images=2, seed=0, progress=False)
    (out / "my_notes.txt").write_text("mine\n")
    with pytest.raises(S.SyntheticError, match="refusing to replace .* 2 images of seed 0"):
        S.ensure_synthetic(out, 3, 0, progress=False)
    assert S.main(["--out", str(out), "--images", "3", "--no-progress"]) == 2
    assert S.is_complete(out, 2, 0) and (out / "my_notes.txt").read_text() == "mine\n"
    assert S.main(["--out", str(out), "--images", "3", "--no-progress", "--force", "--workers", "1"]) == 0
    assert S.is_complete(out, 3, 0) and len(discover(out)) == 3
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".set.") and not p.name.endswith(".lock")] == []


def test_killed_run_leaves_nothing_that_looks_complete(tmp_path, monkeypatch):
    out = tmp_path / "set"
    stale = tmp_path / ".set.tmp-4194305-deadbeef"          # a dead process's leftovers
    stale.mkdir()
    real = S.write_scene
    calls = []

    def dying(root, scene, depth_tiffs=False):
        calls.append(scene.plan.image_id)
        if len(calls) == 3:
            raise KeyboardInterrupt
        real(root, scene, depth_tiffs)

    monkeypatch.setattr(synthetic_dataset, "write_scene", dying)
    with pytest.raises(KeyboardInterrupt):
        S.generate(out, images=5, seed=0, progress=False, workers=1)
    assert not out.exists() and not S.is_complete(out, 5, 0)
    assert [p.name for p in tmp_path.iterdir()] == []


# --------------------------------------------------------------------------
# the shape table
# --------------------------------------------------------------------------

def test_shape_table_is_the_one_list_of_families():
    assert S.SHAPES == tuple(S.SHAPE_TABLE) and len(S.SHAPES) == 8
    assert abs(sum(f.probability for f in S.SHAPE_TABLE.values()) - 1.0) < 1e-12
    # only boxes carry a printed patch
    assert [n for n, f in S.SHAPE_TABLE.items() if f.print_patch is not None] == ["box"]


def test_shape_families_build_centred_solids_with_sites():
    rng = np.random.default_rng(7)
    for name, family in S.SHAPE_TABLE.items():
        for _ in range(20):
            geo = family.geometry(family.dims(rng))
            assert geo.prims and geo.sites and geo.negs, name
            # the centre of every line site lies on the solid (sdf <= 0), and the extent bounds the solid
            for site in geo.sites:
                if site.kind == "line":
                    mid = np.add(site.p, site.q) / 2
                    assert geo.sdf(np.array([mid[0]]), np.array([mid[1]]))[0] <= 0, (name, site)
            ang = np.linspace(-np.pi, np.pi, 64)
            ring = geo.extent + 1.0
            assert (geo.sdf(ring * np.cos(ang), ring * np.sin(ang)) > 0).all(), name


# --------------------------------------------------------------------------
# the registered sources: generated on first use
# --------------------------------------------------------------------------

def _mtimes(root: Path) -> dict:
    return {p: p.stat().st_mtime_ns for p in root.rglob("*")}


@pytest.mark.slow      # over 0.8 s alone (docs/tests.md)
def test_synthetic_source_generates_on_first_use_only(tmp_path):
    root = tmp_path / "set"
    src = build_source("synthetic", root, images=12, seed=0, progress=False)
    assert isinstance(src, CornellSource) and len(src) == 12
    assert S.is_complete(root, 12, 0)
    assert src.names == [f"pcd{i:04d}" for i in S.image_ids(12)]
    # read back like the Cornell set: the scene that was rendered, labels and object ids from the plan
    assert np.array_equal(src.load_rgb(1), S.render(101, 0).rgb)
    plan = S.plan_image(105, 0)
    np.testing.assert_allclose(src.positives(5), plan.pos, atol=1e-3)
    assert src.object_id(5) == plan.object.id
    before = _mtimes(root)
    again = build_source("synthetic", root, images=12, seed=0, progress=False)
    assert _mtimes(root) == before and again.names == src.names
    # other parameters at the same root: refused, the set kept (issue #21: it used to be replaced silently;
    # the default root names the parameters, outputs/data/synthetic-<seed>-<images>, so only a root given
    # by hand can meet another set)
    with pytest.raises(S.SyntheticError, match="refusing to replace .* 12 images of seed 0"):
        build_source("synthetic", root, images=13, seed=0, progress=False)
    assert _mtimes(root) == before and S.is_complete(root, 12, 0)


@pytest.mark.slow      # over 0.8 s alone (docs/tests.md)
def test_synthetic_jacquard_source(tmp_path):
    root = tmp_path / "jq"
    src = build_source("synthetic_jacquard", root, images=3, seed=0, depth_kind="stereo", progress=False)
    assert isinstance(src, JacquardSource) and len(src) == 3 and src.depth_kind == "stereo"
    assert S.is_complete(root, 3, 0, "jacquard")
    assert {src.object_id(i) for i in range(3)} <= {S.object_hash(S.object_of(i, 0)[0], 0) for i in (100, 101, 102)}
    before = _mtimes(root)
    build_source("synthetic_jacquard", root, images=3, seed=0, progress=False)
    assert _mtimes(root) == before


def test_synthetic_source_refuses_unknown_options_and_foreign_folders(tmp_path):
    with pytest.raises(SourceError, match="synthetic"):
        build_source("synthetic", tmp_path / "x", images=2, colour="red")
    foreign = tmp_path / "cornell"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("real data\n")
    with pytest.raises(S.SyntheticError, match="refusing to overwrite"):
        build_source("synthetic", foreign, images=1, progress=False)


def test_cli_help(capsys):
    with pytest.raises(SystemExit) as exc:
        S.main(["--help"])
    assert exc.value.code == 0
    assert "--images" in capsys.readouterr().out


def test_bad_parameters_are_refused(tmp_path):
    with pytest.raises(ValueError):
        S.generate(tmp_path / "x", images=0)
    with pytest.raises(ValueError):
        S.generate(tmp_path / "x", images=1, seed=-1)
