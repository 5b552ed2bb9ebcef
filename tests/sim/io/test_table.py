"""CSV tables: box comments, ids, and errors that name the line and the file id."""

from __future__ import annotations

import numpy as np
import pytest

from sim.io import FormatError, read_frame
from sim.io.frame import box_from_comments, parse_box_comment

HEADER = "id,x,y,z,radius"
ROWS = ["7,1.0,1.0,0.5,0.5", "9,2.0,1.0,0.5,0.5", "8,1.5,1.9,0.5,0.5"]


@pytest.mark.parametrize(
    "comment,box",
    [
        ("# box: 12 10 30", [12.0, 10.0, 30.0]),
        ("# box 12 10", [12.0, 10.0]),
        ("# BOX = 12, 10, 30", [12.0, 10.0, 30.0]),
        ("# Lx=12 Ly=10", [12.0, 10.0]),
        ("#  ly = 10, lx = 12, Lz=30", [12.0, 10.0, 30.0]),
    ],
)
def test_box_comments(tmp_path, comment, box):
    assert parse_box_comment("f", 1, comment) == box
    csv = tmp_path / "p.csv"
    csv.write_text("\n".join(["# written by a DEM code", comment, HEADER, *ROWS]) + "\n")
    fr = read_frame(csv, rescale=False)
    assert fr.periodic == (True, True) and fr.box[:2].tolist() == box[:2]
    assert fr.info["box_from"] == "comment line 2"
    assert box_from_comments(csv) == (box, 2)
    fr2 = read_frame(csv, rescale=False, box=[20.0, 20.0])  # the option wins
    assert fr2.box[:2].tolist() == [20.0, 20.0] and fr2.info["box_from"] == "option"


def test_bad_box_comments(tmp_path):
    assert parse_box_comment("f", 1, "# a plain comment") is None
    for bad in ("# box: 12", "# box: a b", "# Lx=12", "# box 12 -1"):
        with pytest.raises(FormatError, match=r"f:3: "):
            parse_box_comment("f", 3, bad)


def test_ids_and_lines_in_errors(tmp_path):
    csv = tmp_path / "p.csv"
    csv.write_text("\n".join([HEADER, ROWS[0], "", "# note", "9,2,1,0.5,-0.5", ROWS[2]]) + "\n")
    with pytest.raises(
        FormatError, match=r"p\.csv: particle id 9 \(line 5\) has a non-positive diameter"
    ):
        read_frame(csv)
    csv.write_text("\n".join([HEADER, ROWS[0], "", "9,nan,1,0.5,0.5", ROWS[2]]) + "\n")
    with pytest.raises(
        FormatError, match=r"p\.csv: particle id 9 \(line 4\) has a non-finite position"
    ):
        read_frame(csv)
    csv.write_text("\n".join([HEADER, ROWS[0], "# x", ROWS[1], "7,3,3,0.5,0.5"]) + "\n")
    with pytest.raises(FormatError, match=r"duplicate particle id 7 \(lines 2 and 5\)"):
        read_frame(csv)
    csv.write_text("\n".join([HEADER, ROWS[0], "\n", "7.5,3,3,0.5,0.5"]) + "\n")
    with pytest.raises(FormatError, match=r"p\.csv:5: particle id 7\.5 is not an integer"):
        read_frame(csv)
    csv.write_text("\n".join([HEADER, ROWS[0], "", "# x", "9,2,1,0.5,0.5,4", ROWS[2]]) + "\n")
    with pytest.raises(FormatError, match=r"p\.csv:5: expected 5 values"):
        read_frame(csv)
    csv.write_text("\n".join([HEADER, ROWS[0], "", "9,2,1,zz,0.5"]) + "\n")
    with pytest.raises(FormatError, match=r"p\.csv:4: non-numeric value 'zz' in column 'z'"):
        read_frame(csv)
    csv.write_text("\n".join([HEADER, *ROWS]) + "\n")
    fr = read_frame(csv)
    np.testing.assert_array_equal(fr.ids, [7, 9, 8])
    np.testing.assert_array_equal(fr.lines, [2, 3, 4])
    assert fr.describe(1) == "particle id 9 (line 3)"


def test_lammps_ids_in_errors(tmp_path):
    lines = ["ITEM: TIMESTEP", "0", "ITEM: NUMBER OF ATOMS", "3", "ITEM: BOX BOUNDS pp pp ff"]
    lines += ["0 5", "0 5", "0 5", "ITEM: ATOMS id type x y z radius"]
    atoms = ["31 1 1 1 0.5 0.5", "12 1 2 1 0.5 0.5", "20 1 1.5 1.8 0.5 0.0"]
    dump = tmp_path / "d.dump"
    dump.write_text("\n".join(lines + atoms) + "\n")
    with pytest.raises(FormatError, match=r"particle id 20 \(line 12\) has a non-positive"):
        read_frame(dump)
    atoms[2] = "31 1 1.5 1.8 0.5 0.5"
    dump.write_text("\n".join(lines + atoms) + "\n")
    with pytest.raises(FormatError, match=r"duplicate particle id 31 \(lines 10 and 12\)"):
        read_frame(dump)
