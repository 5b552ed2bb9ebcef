import numpy as np
import pytest

from sim import FLOOR, NO_SUPPORT, Packing


def _small():
    pts = np.array([[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [1.0, 1.366, 0.5], [1.0, 0.789, 1.316]])
    sup = np.full((4, 3), NO_SUPPORT)
    sup[:3, 0] = FLOOR
    sup[3] = [0, 1, 2]
    return Packing(
        points=pts,
        box=[4, 4, 10, 0, 0, 0],
        supports=sup,
        is_base=[True, True, True, False],
        stable=[True, True, True, True],
    )


def test_defaults_and_immutability():
    p = _small()
    assert p.n == 4 and p.n_base == 3 and p.n_unstable == 0
    np.testing.assert_array_equal(p.diameters, np.ones(4))
    with pytest.raises(ValueError):
        p.points[0, 0] = 3.0


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("points", np.zeros((4, 2)), "points must have shape"),
        ("box", [4, 4], "box must be"),
        ("box", [0, 4, 10, 0, 0, 0], "Lx, Ly > 0"),
        ("supports", np.zeros((3, 3), int), "supports must have shape"),
        ("supports", np.array([[0, 1, 2]] * 3 + [[0, 1, 7]]), r"supports\[3, 2\] = 7"),
        ("is_base", [True, False], "is_base must have shape"),
        ("diameters", [1, 1, -1, 1], "diameters must be finite and positive"),
    ],
)
def test_validation_names_the_problem(field, value, match):
    good = _small().to_arrays()
    good[field] = value
    with pytest.raises(ValueError, match=match):
        Packing.from_arrays(good)


def test_self_support_refused():
    good = _small().to_arrays()
    sup = good["supports"].copy()
    sup[3] = [3, 1, 2]
    good["supports"] = sup
    with pytest.raises(ValueError, match="lists itself"):
        Packing.from_arrays(good)


@pytest.mark.parametrize("ext", [".npz", ".h5"])
def test_roundtrip_lossless_and_no_overwrite(tmp_path, ext):
    p = _small()
    path = tmp_path / f"p{ext}"
    p.save(path)
    q = Packing.load(path)
    assert p.equals(q)
    with pytest.raises(FileExistsError):
        p.save(path)


def test_minimum_image():
    p = _small()
    d = p.minimum_image(np.array([3.5, -3.9, 2.0]))
    np.testing.assert_allclose(d, [-0.5, 0.1, 2.0], atol=1e-15)
