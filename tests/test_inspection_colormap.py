import numpy as np
import pytest
from _geometry_fixtures import blade

from blade_cam.errors import BladeCamInputError
from blade_cam.inspection import render_deviation_png

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_png_written(tmp_path):
    V, F, _ = blade(rings=11, n=40)
    values = np.abs(V[:, 2]) / 100.0
    out = render_deviation_png(tmp_path / "dev.png", V, F, values, title="test")
    data = out.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 10_000
    # Signed values: diverging map; no temporary files left behind.
    render_deviation_png(tmp_path / "signed.png", V, F, values - 0.3, title="s", vmax=0.5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dev.png", "signed.png"]


def test_nothing_written_on_failure(tmp_path):
    V, F, _ = blade(rings=11, n=40)
    with pytest.raises(BladeCamInputError, match="values: expected shape"):
        render_deviation_png(tmp_path / "x.png", V, F, np.zeros(3), title="t")
    with pytest.raises(BladeCamInputError, match="values: contain NaN"):
        render_deviation_png(tmp_path / "x.png", V, F, np.full(len(V), np.nan), title="t")
    with pytest.raises(BladeCamInputError, match="expected a .png"):
        render_deviation_png(tmp_path / "x.jpg", V, F, np.zeros(len(V)), title="t")
    with pytest.raises(BladeCamInputError, match="does not exist"):
        render_deviation_png(tmp_path / "no" / "x.png", V, F, np.zeros(len(V)), title="t")
    assert list(tmp_path.iterdir()) == []
