"""Property tests of the CLI front end (issue 13): whatever the input, one line, exit 2.

Random option values, truncated and bit-flipped mesh / point / CLDATA files, NaNs and wrong
shapes go through ``blade_cam.cli.main.main`` in-process. The properties: the exit code is
0 or 2 (1 would be an internal error, i.e. a bug), a failure prints exactly one line
``blade-cam: error: ...``, and nothing is left in the output folder after a failure.
Bounded (few examples, no deadline) to fit the test budget.
"""

import contextlib
import io
import math
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from blade_cam.cli.main import main
from blade_cam.io import write_mesh, write_points

FUZZ = settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)


def _cli(argv) -> tuple[int, list[str]]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code
    return code, err.getvalue().strip().splitlines()


def _assert_clean_failure(code, err, folder: Path | None = None):
    assert code == 2, err
    assert len(err) == 1 and err[0].startswith("blade-cam: error: "), err
    if folder is not None:
        assert list(folder.iterdir()) == []


def _small_mesh():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return V, F


def _seed_bytes(kind: str) -> bytes:
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"x.{kind}"
        if kind in ("ply", "stl", "obj"):
            write_mesh(p, *_small_mesh())
        else:
            rng = np.random.default_rng(0)
            pts = rng.normal(size=(300, 3))
            if kind == "xyz":
                np.savetxt(p, pts)
            elif kind == "npy":
                np.save(p, pts)
            else:
                write_points(p, pts)
        return p.read_bytes()


SEEDS = {k: _seed_bytes(k) for k in ("ply", "stl", "obj", "xyz", "npy")}

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.sampled_from(["", " ", "1e-9", "1e9", "-0", "0x10", "1_000", "nan", "inf", "3mm"]),
)


@FUZZ
@given(
    option=st.sampled_from(
        [
            ("reconstruct", "--seed"),
            ("reconstruct", "--step-tolerance"),
            ("reconstruct", "--match-points"),
            ("toolpaths", "--tool-diameter"),
            ("toolpaths", "--scallop"),
            ("toolpaths", "--shank-diameter"),
            ("toolpaths", "--feed"),
            ("repair", "--spindle-rpm"),
            ("repair", "--tool-number"),
            ("make-case", "--seed"),
        ]
    ),
    value=numbers,
)
def test_any_option_value_is_a_clean_exit_2_before_any_work(option, value):
    command, flag = option
    text = repr(value) if isinstance(value, float) and not math.isfinite(value) else str(value)
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d) / "out"
        folder.mkdir()
        missing = Path(d) / "nodir"
        positional = {
            "reconstruct": ["n.ply", "s.ply", "-o", missing / "o.ply"],
            "toolpaths": ["n.ply", "-o", missing / "p.npz"],
            "repair": ["n.ply", "s.ply", "-o", missing / "R"],
            "make-case": [missing / "c"],
        }[command]
        # A valid value fails on the output folder, an invalid one on the option: both
        # before any work, both one line.
        code, err = _cli([command, *positional, f"{flag}={text}"])
        _assert_clean_failure(code, err, folder)
        assert flag in err[0] or "nodir" in err[0]


def _mutate(data: bytes, cut: float, flips: list[int], nan_at: float) -> bytes:
    b = bytearray(data[: max(1, int(len(data) * cut))])
    for f in flips:
        b[f % len(b)] ^= 1 << (f % 8)
    if nan_at < 0.5 and len(b) > 8:  # write a NaN over some bytes
        i = int(nan_at * 2 * (len(b) - 8))
        b[i : i + 3] = b"nan"
    return bytes(b)


mutations = st.tuples(
    st.floats(min_value=0.0, max_value=1.0),
    st.lists(st.integers(min_value=0, max_value=10**6), max_size=6),
    st.floats(min_value=0.0, max_value=1.0),
)


@FUZZ
@given(kind=st.sampled_from(["ply", "stl", "obj"]), m=mutations)
def test_damaged_mesh_files_never_crash_the_cli(kind, m):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"bad.{kind}"
        path.write_bytes(_mutate(SEEDS[kind], *m))
        out = Path(d) / "out"
        out.mkdir()
        code, err = _cli(["convert", "mesh", path, "-o", out / "m.npz"])
        if code != 0:
            _assert_clean_failure(code, err, out)
        else:
            data = np.load(out / "m.npz")
            assert np.isfinite(data["vertices"]).all()


@FUZZ
@given(kind=st.sampled_from(["ply", "xyz", "npy"]), m=mutations)
def test_damaged_point_files_never_crash_the_cli(kind, m):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"bad.{kind}"
        path.write_bytes(_mutate(SEEDS[kind], *m))
        out = Path(d) / "out"
        out.mkdir()
        code, err = _cli(["convert", "points", path, "-o", out / "p.npz"])
        if code != 0:
            _assert_clean_failure(code, err, out)
        else:
            pts = np.load(out / "p.npz")["points"]
            assert pts.ndim == 2 and pts.shape[1] == 3 and np.isfinite(pts).all()


CLDATA = (
    b"PARTNO/FUZZ\nUNITS/MM\nCUTTER/6,3\nTHICK/0.5\nRAPID\nGOTO/0,0,10,0,0,1\n"
    b"FEDRAT/500,MMPM\nGOTO/1,0,0,0,0,1\nGOTO/2,0,0,0,0.6,0.8\nFINI\n"
)


@FUZZ
@given(m=mutations)
def test_damaged_cldata_never_crashes_the_cli(m):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "bad.cl"
        path.write_bytes(_mutate(CLDATA, *m))
        out = Path(d) / "out"
        out.mkdir()
        code, err = _cli(["convert", "cldata", path, "-o", out / "c.npz"])
        if code != 0:
            _assert_clean_failure(code, err, out)


@FUZZ
@given(
    shape=st.sampled_from([(0, 3), (5, 2), (5, 4), (5,), (2, 3, 3), (300, 3)]),
    dtype=st.sampled_from(["f8", "f4", "i4", "U3", "O", "c16", "?"]),
    poison=st.sampled_from([None, np.nan, np.inf]),
)
def test_npy_of_any_shape_and_dtype_is_refused_or_read(shape, dtype, poison):
    with tempfile.TemporaryDirectory() as d:
        arr = np.ones(shape).astype(dtype) if dtype != "O" else np.empty(shape, dtype=object)
        if poison is not None and dtype in ("f8", "f4", "c16") and arr.size:
            arr.flat[arr.size // 2] = poison
        path = Path(d) / "s.npy"
        np.save(path, arr, allow_pickle=True)
        out = Path(d) / "out"
        out.mkdir()
        code, err = _cli(["convert", "points", path, "-o", out / "p.npz"])
        if code != 0:
            _assert_clean_failure(code, err, out)
        else:
            poisoned = poison is not None and dtype in ("f8", "f4")
            assert shape == (300, 3) and not poisoned and dtype in ("f8", "f4", "i4"), err


@FUZZ
@given(
    name=st.one_of(st.text(min_size=0, max_size=40), st.sampled_from(["a\x00b", "\x00"])),
    suffix=st.sampled_from(["", ".ply", ".PLY", ".obj", ".json", ".npz", ".txt"]),
)
def test_any_output_name_is_checked_in_one_line(name, suffix):
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        out = str(folder / name) + suffix if name else name + suffix
        code, err = _cli(["reconstruct", folder / "n.ply", folder / "s.ply", "-o", out, "--quiet"])
        _assert_clean_failure(code, err)
        leftovers = [p for p in folder.rglob("*") if p.name.startswith(".")]
        assert leftovers == []
