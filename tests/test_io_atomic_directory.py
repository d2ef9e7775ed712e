"""A folder of outputs published as one set: io.atomic.atomic_directory."""

import pytest

from blade_cam.errors import BladeCamInputError
from blade_cam.io.atomic import atomic_directory


def test_a_new_set_replaces_the_old_one_whole(tmp_path):
    out = tmp_path / "out"
    with atomic_directory(out) as work:
        (work / "a.txt").write_text("1", encoding="utf-8")
        assert not out.exists()  # nothing visible before the block ends
    assert sorted(p.name for p in out.iterdir()) == ["a.txt"]
    with atomic_directory(out) as work:
        (work / "b.txt").write_text("2", encoding="utf-8")
    assert sorted(p.name for p in out.iterdir()) == ["b.txt"]  # no mix of generations
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_a_failed_or_interrupted_set_leaves_the_previous_one_and_nothing_else(tmp_path, exc):
    out = tmp_path / "out"
    with atomic_directory(out) as work:
        (work / "a.txt").write_text("old", encoding="utf-8")
    with pytest.raises(exc), atomic_directory(out) as work:
        (work / "a.txt").write_text("new", encoding="utf-8")
        (work / "b.txt").write_text("new", encoding="utf-8")
        raise exc
    assert sorted(p.name for p in out.iterdir()) == ["a.txt"]
    assert (out / "a.txt").read_text(encoding="utf-8") == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    # A first run that fails leaves no folder at all.
    with pytest.raises(exc), atomic_directory(tmp_path / "new"):
        raise exc
    assert not (tmp_path / "new").exists()


def test_atomic_directory_refuses_a_file_or_a_missing_parent(tmp_path):
    (tmp_path / "f").write_text("x", encoding="utf-8")
    with pytest.raises(BladeCamInputError, match="not a folder"), atomic_directory(tmp_path / "f"):
        pass
    with pytest.raises(BladeCamInputError, match="parent folder"):
        with atomic_directory(tmp_path / "no" / "out"):
            pass
