"""Text scans: separators and decimal commas are told apart (a European CSV was misread)."""

from __future__ import annotations

import numpy as np
import pytest

from blade_cam.errors import BladeCamInputError
from blade_cam.io.points_io import read_points

P = np.array([[12.5, -3.25, 7.0], [0.125, 40.0, -1.5], [100.0, 2.75, 3.0]])


@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("eu.csv", "x;y;z\n12,5;-3,25;7\n0,125;40,0;-1,5\n100;2,75;3,0\n"),
        ("eu_tab.txt", "12,5\t-3,25\t7,0\n0,125\t40\t-1,5\n100,0\t2,75\t3\n"),
        ("eu_cols.csv", "X;Y;Z;R\n12,5;-3,25;7;200\n0,125;40;-1,5;120\n100;2,75;3;40\n"),
        ("comma.csv", "x,y,z\n12.5,-3.25,7\n0.125,40,-1.5\n100,2.75,3\n"),
        ("comma_space.csv", "12.5, -3.25, 7\n0.125, 40, -1.5\n100, 2.75, 3\n"),
        ("cols.xyz", "X Y Z NX NY NZ\n12.5 -3.25 7 0 0 1\n0.125 40 -1.5 0 1 0\n100 2.75 3 1 0 0\n"),
        ("crlf.xyz", "12.5 -3.25 7\r\n0.125 40 -1.5\r\n100 2.75 3\r\n"),
        # quoted fields (read as no points at all before), and a header naming the columns
        # (an index column first was read as x, and z dropped)
        ("quoted.csv", '"X","Y","Z"\n"12.5","-3.25","7"\n"0.125","40","-1.5"\n"100","2.75","3"\n'),
        ("id.csv", "id,x,y,z\n0,12.5,-3.25,7\n1,0.125,40,-1.5\n2,100,2.75,3\n"),
        ("cc.txt", "//Idx Z Y X\n0 7 -3.25 12.5\n1 -1.5 40 0.125\n2 3 2.75 100\n"),
        (
            "units.txt",
            "n\tX [mm]\tY [mm]\tZ (mm)\n5\t12.5\t-3.25\t7\n6\t0.125\t40\t-1.5\n7\t100\t2.75\t3\n",
        ),
    ],
)
def test_text_scans_read_the_same_points_whatever_the_separators(tmp_path, name, text):
    path = tmp_path / name
    path.write_bytes(text.encode())
    np.testing.assert_array_equal(read_points(path), P)


def test_a_thousands_separator_is_refused_naming_the_line(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("1,5;2,0;3,0\n1.000,5;2,0;3,0\n")
    with pytest.raises(BladeCamInputError, match=r"bad\.csv:2: expected numbers"):
        read_points(path)
