"""Issue 13: no NaN in a report, seeds and faces checked, outputs written as one set."""

import json

import numpy as np
import pytest

from blade_cam.errors import BladeCamInputError, BladeCamInternalError
from blade_cam.io.atomic import atomic_outputs, check_output_file, check_output_folder
from blade_cam.io.json_io import write_json
from blade_cam.io.validation import as_mesh, as_number_in_range, as_seed
from blade_cam.reconstruction import ReconstructionConfig, reconstruct


@pytest.mark.parametrize(
    ("doc", "field"),
    [
        ({"simulation": {"scallop_mm": float("nan")}}, "'simulation.scallop_mm'"),
        ({"a": [1.0, np.float32("inf")]}, "'a[1]'"),
        ({"steps": {"x": np.array([[0.0], [np.nan]])}}, "element 1 of an array 'steps.x'"),
    ],
)
def test_write_json_refuses_non_finite_numbers_naming_the_field(tmp_path, doc, field):
    out = tmp_path / "r.json"
    with pytest.raises(BladeCamInternalError, match="non-finite") as err:
        write_json(out, doc)
    assert field in str(err.value) and str(out) in str(err.value)
    assert list(tmp_path.iterdir()) == []


def test_write_json_converts_numpy_values(tmp_path):
    out = write_json(tmp_path / "r.json", {"i": np.int64(3), "b": np.bool_(True), "v": np.ones(2)})
    assert json.loads(out.read_text()) == {"i": 3, "b": True, "v": [1.0, 1.0]}


@pytest.mark.parametrize("seed", [-1, 1.5, "abc", True, 2**40, None])
def test_bad_seeds_are_refused(seed):
    with pytest.raises(BladeCamInputError, match="seed: expected a non-negative integer"):
        as_seed(seed)


@pytest.mark.parametrize("seed", [-1, 1.5, "abc"])
def test_reconstruction_config_seed_refused_before_any_work(seed):
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    F = np.array([[0, 1, 2]])
    with pytest.raises(BladeCamInputError, match="config.seed"):
        reconstruct((V, F), np.zeros((10, 3)), ReconstructionConfig(seed=seed))


def test_faces_given_as_strings_are_refused():
    V = np.eye(3)
    with pytest.raises(BladeCamInputError, match="face indices must be integers, got str"):
        as_mesh(V, [["0", "1", "2"]], name="nominal")
    with pytest.raises(BladeCamInputError, match="face indices must be integers"):
        as_mesh(V, [[0, 1, np.nan]], name="nominal")


def test_number_in_range_names_the_option():
    assert as_number_in_range("0.5", name="--x", low=0, high=1) == 0.5
    with pytest.raises(BladeCamInputError, match=r"--x: expected a number in \[0, 1\] mm"):
        as_number_in_range(2.0, name="--x", low=0, high=1, unit="mm")
    with pytest.raises(BladeCamInputError, match="expected an integer"):
        as_number_in_range(1.5, name="--n", low=0, high=9, integer=True)


def test_outputs_are_one_set(tmp_path):
    a, b = tmp_path / "a.ply", tmp_path / "b.json"
    a.write_text("old")
    with pytest.raises(RuntimeError), atomic_outputs(a, b) as (ta, tb):
        ta.write_text("new")
        tb.write_text("{}")
        raise RuntimeError("second step failed")
    assert a.read_text() == "old" and not b.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.ply"]
    with atomic_outputs(a, None, b) as (ta, none, tb):
        assert none is None
        ta.write_text("new")
        tb.write_text("{}")
    assert a.read_text() == "new" and b.read_text() == "{}"


def test_output_checks(tmp_path):
    (tmp_path / "d.ply").mkdir()
    (tmp_path / "f").write_text("")
    with pytest.raises(BladeCamInputError, match="is an existing folder"):
        check_output_file(tmp_path / "d.ply")
    with pytest.raises(BladeCamInputError, match=r"-o .*nodir does not exist"):
        check_output_file(tmp_path / "nodir" / "x.ply", option="-o")
    with pytest.raises(BladeCamInputError, match="cannot write in folder /proc"):
        check_output_file("/proc/x.ply")
    with pytest.raises(BladeCamInputError, match="exists and is not a folder"):
        check_output_folder(tmp_path / "f")
    with pytest.raises(BladeCamInputError, match="parent folder"):
        check_output_folder(tmp_path / "no" / "deeper")
    assert check_output_folder(tmp_path / "new") == tmp_path / "new"
    assert not (tmp_path / "new").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.ply", "f"]


def test_output_names_with_nul_are_refused():
    with pytest.raises(BladeCamInputError, match="cannot hold NUL"):
        check_output_file("a\x00.ply", option="-o")
    with pytest.raises(BladeCamInputError, match="cannot hold NUL"):
        check_output_folder("a\x00")
