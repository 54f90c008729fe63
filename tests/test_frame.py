"""Frame: validation, immutability, selection, coercion."""

import numpy as np
import pytest

import gelnet
from gelnet.errors import InvalidInputError


def test_float32_input_becomes_float64(rng):
    pos = (rng.random((10, 3)) * 5).astype(np.float32)
    f = gelnet.Frame(pos, np.float32(0.5), gelnet.Box.cube(10))
    assert f.positions.dtype == np.float64 and f.radii.dtype == np.float64
    np.testing.assert_array_equal(f.positions, pos.astype(np.float64))


def test_arrays_are_read_only_copies():
    pos = np.zeros((2, 3))
    pos[1] = 3
    f = gelnet.Frame(pos, [1, 1], gelnet.Box.cube(10))
    pos[0, 0] = 99
    assert f.positions[0, 0] == 0
    with pytest.raises(ValueError):
        f.positions[0, 0] = 1


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(positions=[[np.nan, 0, 0]], radii=[1.0]), "finite"),
        (dict(positions=[[np.inf, 0, 0]], radii=[1.0]), "finite"),
        (dict(positions=[[0, 0]], radii=[1.0]), "shape"),
        (dict(positions=[[0, 0, 0]], radii=[-1.0]), "> 0"),
        (dict(positions=[[0, 0, 0]], radii=[0.0]), "> 0"),
        (dict(positions=[[0, 0, 0]], radii=None), "missing"),
        (dict(positions=[[0, 0, 0], [1, 1, 1]], radii=[1.0]), "shape"),
        (dict(positions=[[0, 0, 0]], radii=[np.nan]), "finite"),
    ],
)
def test_bad_input_is_rejected(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        gelnet.Frame(box=gelnet.Box.cube(10), **kwargs)


def test_ids_types_and_select():
    f = gelnet.Frame(
        np.arange(12.0).reshape(4, 3), [1, 2, 1, 2], gelnet.Box.cube(50), typeid=[0, 1, 0, 1], types=["S", "L"], ids=[10, 11, 12, 13]
    )
    assert list(f.type_names) == ["S", "L", "S", "L"]
    sub = f.select(f.typeid == 1)
    assert list(sub.ids) == [11, 13] and sub.n_particles == 2
    assert list(f.drop_types("L").ids) == [10, 12]
    with pytest.raises(InvalidInputError, match="unique"):
        gelnet.Frame(np.zeros((2, 3)), 1, gelnet.Box.cube(10), ids=[1, 1])
    with pytest.raises(InvalidInputError, match="typeid"):
        gelnet.Frame(np.zeros((2, 3)), 1, gelnet.Box.cube(10), typeid=[0, 2], types=["A", "B"])


def test_strain_is_separate_from_tilt():
    box = gelnet.Box(10, 10, 10, xy=-0.3)
    f = gelnet.Frame(np.zeros((1, 3)), 1, box, strain=1.7)
    assert f.strain == 1.7 and f.box.xy == -0.3
    g = f.replace(strain=2.0)
    assert g.strain == 2.0 and f.strain == 1.7


def test_as_frame_tuple():
    from gelnet.io import as_frame

    f = as_frame((gelnet.Box.cube(10), np.zeros((1, 3)), [0.5]))
    assert f.n_particles == 1 and f.radii[0] == 0.5
    with pytest.raises(InvalidInputError, match="takes a gelnet.Frame"):
        as_frame(42, "f")


@pytest.mark.parametrize("kw", [dict(typeid=np.array([0, 0.9]), types=["S", "L"]), dict(ids=np.array([1.5, 2.7])),
                                dict(images=np.array([[np.nan, 0, 0], [0, 0, 0]]))])
def test_integer_fields_are_not_truncated(kw):
    from gelnet.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match="must hold integers.*silently truncate"):
        gelnet.Frame(np.array([[0, 0, 0], [3, 0, 0.0]]), 1.0, gelnet.Box(10, 10, 10), **kw)
    # whole floats are integers
    f = gelnet.Frame(np.array([[0, 0, 0], [3, 0, 0.0]]), 1.0, gelnet.Box(10, 10, 10), typeid=np.array([0.0, 1.0]),
                     types=["S", "L"])
    assert f.typeid.tolist() == [0, 1]


def test_complex_positions_are_refused():
    from gelnet.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match="must be real numbers"):
        gelnet.Frame(np.array([[0, 0, 0], [3, 0, 0]]) + 1j, 1.0, gelnet.Box(10, 10, 10))
