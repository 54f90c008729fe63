"""Property-based fuzzing of every reader and of Frame / contact_network inputs (hypothesis).

Property, everywhere: gelnet raises a :class:`gelnet.errors.GelnetError` subclass, or returns a result equal to
an independent reference (gsd's own reader for GSD files, a plain numpy conversion for tables, an O(N^2)
minimum-image search for contacts). Inputs: random bytes under every reader's suffixes, truncations at every
chunk boundary of valid GSD files, byte flips in valid GSD files, dtype / value / column mutations of valid
tables, extreme magnitudes (NaN, inf, 1e308, subnormals, 1e17 offsets).

The default run is bounded and reproducible (``derandomize=True``, a fixed example budget, well under 30 s);
``-m slow`` runs the same properties with 40x the examples and fresh randomness.
"""

from __future__ import annotations

import struct
import tempfile
import warnings
from pathlib import Path

import gsd.hoomd
import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gelnet
import gelnet.io
from gelnet.errors import GelnetError

_COMMON = dict(deadline=None, database=None, suppress_health_check=list(HealthCheck), print_blob=True)
FAST = settings(derandomize=True, **_COMMON)
SLOW = settings(derandomize=False, **_COMMON)
SLOW_FACTOR = 40


def fuzz(n_fast: int, **strategies):
    """Decorator pair: a bounded fixed-seed test and a ``slow`` one with SLOW_FACTOR x the examples."""

    def make(prop):
        fast = settings(FAST, max_examples=n_fast)(given(**strategies)(prop))
        slow = pytest.mark.slow(settings(SLOW, max_examples=SLOW_FACTOR * n_fast)(given(**strategies)(prop)))
        return fast, slow

    return make


def outcome(path, **options):
    """("error", exc) for a GelnetError, ("ok", frames) for a result; anything else propagates (a failure)."""
    # underflow to subnormals or zero is numpy's silent default, not a failure; overflow still raises
    with warnings.catch_warnings(), np.errstate(under="ignore"):
        warnings.simplefilter("ignore")  # library chatter (MDAnalysis, gsd) is not the property
        try:
            with gelnet.io.open(path, **options) as t:
                n = len(t)
                return "ok", [t[k] for k in sorted({0, n - 1, n // 2})] if n else []
        except GelnetError as exc:
            assert str(exc).strip(), "empty error message"
            return "error", exc


# ---------------------------------------------------------------------------- random bytes, every reader
SUFFIXES = ("gsd", "csv", "tsv", "txt", "parquet", "pdb", "xyz", "data", "dcd", "xtc", "h5", "lammpstrj", "")
MAGICS = (b"", bytes.fromhex("df65df65df65df65"), b"PAR1", b"\x89HDF\r\n\x1a\n", b"x,y,z,radius\n")


def _random_bytes(suffix, magic, body):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / (f"f.{suffix}" if suffix else "f")
        p.write_bytes(magic + body)
        kind, _ = outcome(p)
        assert kind in ("ok", "error")


test_random_bytes, test_random_bytes_long = fuzz(
    80, suffix=st.sampled_from(SUFFIXES), magic=st.sampled_from(MAGICS), body=st.binary(max_size=600)
)(_random_bytes)


# ---------------------------------------------------------------------------- GSD: reference and layout
SOLVENT = ("W", "solvent", "Solvent", "DPD")


def reference_gsd(path):
    """Frames as gsd.hoomd reads them, converted by hand: (positions, radii, box) per frame."""
    out = []
    with gsd.hoomd.open(str(path)) as t:
        for k in sorted({0, len(t) - 1, len(t) // 2}) if len(t) else []:
            g = t[k]
            types = list(g.particles.types)
            keep = ~np.isin(np.asarray(types, dtype=object)[np.asarray(g.particles.typeid)], SOLVENT)
            out.append((np.asarray(g.particles.position, np.float64)[keep],
                        np.asarray(g.particles.diameter, np.float64)[keep] / 2,
                        np.asarray(g.configuration.box, np.float64)))
    return out


def check_gsd(path):
    kind, got = outcome(path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            want = reference_gsd(path)
    except Exception:  # noqa: BLE001 - gsd itself cannot read it: gelnet must have refused it
        assert kind == "error", "gelnet read a GSD file that gsd cannot"
        return kind
    if kind == "ok":
        assert len(got) == len(want)
        for f, (pos, radii, box) in zip(got, want):
            np.testing.assert_array_equal(f.positions, pos)
            np.testing.assert_array_equal(f.radii, radii)
            np.testing.assert_array_equal(f.box.to_hoomd(), box)
    return kind


def _gsd_bytes(precision="double"):
    rng = np.random.default_rng(7)
    frames = []
    for k, n in enumerate((12, 12, 9)):
        box = gelnet.Box(10, 11, 12, xy=0.2)
        pos = box.cartesian(rng.uniform(-0.5, 0.5, (n, 3)))
        typeid = np.arange(n) % 2
        frames.append(gelnet.Frame(pos, np.where(typeid, 1.0, 0.5), box, typeid=typeid, types=("S", "L"), step=k))
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "v.gsd"
        gelnet.io.write_gsd(p, frames, precision=precision)
        return p.read_bytes()


_TYPE_SIZE = {1: 1, 2: 2, 3: 4, 4: 8, 5: 1, 6: 2, 7: 4, 8: 8, 9: 4, 10: 8, 11: 1}


def chunk_boundaries(data: bytes) -> list[int]:
    """Every offset where a GSD region starts or ends: header, each chunk, the index and the name list."""
    magic, index_loc, index_n, names_loc, names_n = struct.unpack_from("<5Q", data, 0)
    assert magic == 0x65DF65DF65DF65DF
    cuts = {0, 8, 256, index_loc, index_loc + 32 * index_n, names_loc, len(data)}
    for e in range(index_n):
        off = index_loc + 32 * e
        if off + 32 > len(data):
            break
        frame, n, loc, m, ident, typ, flags = struct.unpack_from("<QQqIHBB", data, off)
        if loc <= 0:
            continue
        cuts |= {off, off + 32, loc, loc + n * m * _TYPE_SIZE.get(typ, 1)}
    return sorted(c for c in cuts if 0 <= c <= len(data))


@pytest.mark.parametrize("precision", ["double", "single"])
def test_truncation_at_every_chunk_boundary(precision):
    data = _gsd_bytes(precision)
    cuts = chunk_boundaries(data)
    assert len(cuts) > 30  # the layout parse found the chunks
    kinds = []
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "t.gsd"
        for c in cuts + [c - 1 for c in cuts if c] + [c + 1 for c in cuts if c < len(data)]:
            p.write_bytes(data[:c])
            kinds.append(check_gsd(p))
    assert "error" in kinds and "ok" in kinds  # the full file reads; truncated ones are refused


VALID_GSD = _gsd_bytes()


def _byte_flips(flips):
    data = bytearray(VALID_GSD)
    for pos, mask in flips:
        data[pos % len(data)] ^= mask
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "flip.gsd"
        p.write_bytes(bytes(data))
        check_gsd(p)


test_gsd_byte_flips, test_gsd_byte_flips_long = fuzz(
    150, flips=st.lists(st.tuples(st.integers(0, 2**31), st.integers(1, 255)), min_size=1, max_size=6)
)(_byte_flips)


# ---------------------------------------------------------------------------- tables: mutations
BASE_COLUMNS = ("x", "y", "z", "radius", "frame", "particle", "type")
CASTS = ("float32", "int64", "int8", "str", "bool", "datetime", "timedelta", "category", "complex", "object-mixed")
VALUES = ("nan", "inf", "-inf", "1e308", "subnormal", "1e17", "-1e17", "0", "-1", "1.5")


def base_table(n, n_frames, seed):
    rng = np.random.default_rng(seed)
    frame = np.sort(rng.integers(0, n_frames, n))
    particle = np.zeros(n, dtype=np.int64)
    for f in np.unique(frame):
        m = frame == f
        particle[m] = rng.permutation(int(m.sum()))
    return pd.DataFrame({"x": rng.uniform(0, 20, n), "y": rng.uniform(0, 20, n), "z": rng.uniform(0, 8, n),
                         "radius": rng.choice([0.5, 1.0], n), "frame": frame, "particle": particle,
                         "type": rng.choice(["S", "L"], n)})


def mutate(df, column, op, arg, row):
    df = df.copy()
    if op == "drop":
        return df.drop(columns=[column])
    if op == "cast":
        s = df[column]
        if arg == "float32":
            df[column] = s.astype(np.float32) if s.dtype.kind in "iuf" else s
        elif arg == "int64":
            df[column] = s.astype(np.int64) if s.dtype.kind in "iuf" else s
        elif arg == "int8":
            df[column] = s.astype(np.int8) if s.dtype.kind in "iuf" else s
        elif arg == "str":
            df[column] = s.astype(str)
        elif arg == "bool":
            df[column] = s.astype(bool) if s.dtype.kind in "iufb" else s.astype(str).str.len() > 0
        elif arg == "datetime":
            df[column] = pd.to_datetime(np.arange(len(s)), unit="s")
        elif arg == "timedelta":
            df[column] = pd.to_timedelta(np.arange(len(s)), unit="s")
        elif arg == "category":
            df[column] = s.astype("category")
        elif arg == "complex":
            df[column] = s.astype(complex) if s.dtype.kind in "iuf" else s
        elif arg == "object-mixed":
            vals = s.astype(object).to_numpy(copy=True)
            vals[row % len(vals)] = "n/a"
            df[column] = vals
        return df
    # op == "value"
    value = {"nan": np.nan, "inf": np.inf, "-inf": -np.inf, "1e308": 1e308, "subnormal": 5e-324, "1e17": 1e17,
             "-1e17": -1e17, "0": 0.0, "-1": -1.0, "1.5": 1.5}[arg]
    s = df[column]
    if s.dtype.kind in "iu" and not float(value).is_integer():
        s = s.astype(np.float64)
    elif s.dtype.kind in "iu":
        s = s.astype(np.float64)
    elif s.dtype.kind == "O":
        s = s.astype(object)
    s = s.copy()
    s.iloc[row % len(s)] = value
    df[column] = s
    return df


ANY = object()


def reference_table(df):
    """The frames a particle table means, by plain numpy; None when the table is not valid input."""
    cols = set(df.columns)
    if not {"x", "y", "z", "radius"} <= cols:
        return None
    num = {}
    for c in ("x", "y", "z", "radius", "frame", "particle"):
        if c not in cols:
            continue
        s = df[c]
        if isinstance(s.dtype, pd.CategoricalDtype):  # a category of numbers means those numbers
            s = s.astype(s.cat.categories.dtype)
        if s.dtype.kind in "iuf":
            v = s.to_numpy(np.float64)
        elif s.dtype.kind == "O" and all(isinstance(e, str) for e in s):
            try:
                v = np.array([float(e) for e in s])
            except ValueError:
                return None
        else:
            return None
        if not np.all(np.isfinite(v)):
            return None
        num[c] = v
    if np.any(num["radius"] <= 0):
        return None
    if max(float(np.abs(num[a]).max()) for a in "xyz") > 1e99:
        return ANY  # beyond Box's length range: refusing (with a GelnetError) or reading are both right
    for c in ("frame", "particle"):
        if c in num and (np.any(num[c] != np.round(num[c])) or np.any(np.abs(num[c]) > 2**53)):
            return None
    frame = num.get("frame", np.zeros(len(df)))
    out = []
    for f in np.unique(frame):
        rows = np.flatnonzero(frame == f)
        if "particle" in num:
            ids = num["particle"][rows]
            if len(np.unique(ids)) != len(ids):
                return None
            rows = rows[np.argsort(ids, kind="stable")]
        out.append((int(f), np.stack([num[a][rows] for a in "xyz"], axis=1), num["radius"][rows]))
    return out


def _table_mutation(n, n_frames, seed, column, op, arg, row, via):
    df = mutate(base_table(n, n_frames, seed), column, op, arg, row)
    with tempfile.TemporaryDirectory() as d:
        if via == "frame":
            source = df
        elif via == "csv":
            source = Path(d) / "t.csv"
            df.to_csv(source, index=False)
            df = pd.read_csv(source)  # what the file means is what pandas reads back
        else:
            source = Path(d) / "t.parquet"
            try:
                df.to_parquet(source)
            except Exception:  # noqa: BLE001 - pyarrow cannot store this mutation: nothing to test
                return
        with warnings.catch_warnings(), np.errstate(under="ignore"):
            warnings.simplefilter("ignore")
            try:
                with gelnet.io.open(source) as t:
                    got = [t[k] for k in range(len(t))]
                kind = "ok"
            except GelnetError:
                kind = "error"
        if via == "parquet":
            df = pd.read_parquet(source)
        want = reference_table(df)
        if want is ANY:
            return
        if want is None:
            assert kind == "error", f"gelnet read a table that is not valid input:\n{df}"
            return
        assert kind == "ok", "gelnet refused a valid table"
        assert [f.step for f in got] == [w[0] for w in want]
        extent = np.ptp(np.concatenate([w[1] for w in want]), axis=0) if want else 0
        for f, (_, pos, radii) in zip(got, want):
            np.testing.assert_array_equal(f.positions, pos)
            np.testing.assert_array_equal(f.radii, radii)
        assert np.all(extent >= 0)


MUTATIONS = st.one_of(
    st.tuples(st.just("drop"), st.just("")),
    st.tuples(st.just("cast"), st.sampled_from(CASTS)),
    st.tuples(st.just("value"), st.sampled_from(VALUES)),
)

def _table_case(n, n_frames, seed, column, mutation, row, via):
    _table_mutation(n, n_frames, seed, column, mutation[0], mutation[1], row, via)


test_table_mutations, test_table_mutations_long = fuzz(
    150,
    n=st.integers(1, 12), n_frames=st.integers(1, 3), seed=st.integers(0, 2**16),
    column=st.sampled_from(BASE_COLUMNS), mutation=MUTATIONS, row=st.integers(0, 100),
    via=st.sampled_from(("frame", "csv", "parquet")),
)(_table_case)


# ---------------------------------------------------------------------------- Frame and contact_network
MAGNITUDES = st.one_of(
    st.floats(-30, 30), st.sampled_from([np.nan, np.inf, -np.inf, 1e308, -1e308, 5e-324, 1e17, 1e12, 0.0]),
)


def reference_contacts(pos, radii, L, periodic, delta):
    d = pos[None, :, :] - pos[:, None, :]
    for k in range(3):
        if periodic[k]:
            d[..., k] -= L[k] * np.round(d[..., k] / L[k])
    h = np.sqrt((d**2).sum(-1)) - radii[:, None] - radii[None, :]
    return h


def _frame_and_contacts(n, coords, radius, lengths, periodic, delta, offset):
    from gelnet.topology import contact_network

    pos = np.resize(np.asarray(coords, dtype=np.float64), (n, 3)) + offset if n else np.zeros((0, 3))
    radii = np.resize(np.asarray(radius, dtype=np.float64), n)
    with warnings.catch_warnings(), np.errstate(under="ignore"):
        warnings.simplefilter("ignore")
        try:
            box = gelnet.Box(*lengths, periodic=tuple(periodic))
            frame = gelnet.Frame(pos, radii, box)
            net = contact_network(frame, delta=delta)
        except GelnetError:
            return
    # a result: the inputs were valid, and the bonds are those of the O(N^2) reference
    assert np.all(np.isfinite(pos)) and np.all(radii > 0) and delta >= 0
    L = np.asarray(lengths, dtype=np.float64)
    with np.errstate(all="ignore"):
        h = reference_contacts(pos, radii, L, periodic, delta)
    iu = np.triu_indices(n, 1)
    with np.errstate(under="ignore"):
        tol = 64 * float(np.spacing(np.abs(pos).max() if n else 1.0)) + 1e-9 * max(delta, 1e-12)
    sure = np.abs(h[iu] - delta) > tol
    want = {(int(a), int(b)) for a, b, s, hh in zip(*iu, sure, h[iu]) if s and hh <= delta}
    got = set(zip(net.i.tolist(), net.j.tolist()))
    unsure = {(int(a), int(b)) for a, b, s in zip(*iu, sure) if not s}
    assert got - unsure == want
    np.testing.assert_allclose(net.h, [h[a, b] for a, b in zip(net.i, net.j)], rtol=0, atol=max(tol, 1e-9))


test_frame_and_contacts, test_frame_and_contacts_long = fuzz(
    200,
    n=st.integers(0, 14),
    coords=st.lists(MAGNITUDES, min_size=1, max_size=42),
    radius=st.lists(st.one_of(st.floats(0.2, 2.0), st.sampled_from([0.0, -1.0, np.nan, np.inf, 1e300, 1e-300])),
                    min_size=1, max_size=14),
    lengths=st.tuples(*[st.one_of(st.floats(0.5, 80), st.sampled_from([0.0, -5.0, np.nan, np.inf, 1e300]))] * 3),
    periodic=st.tuples(st.booleans(), st.booleans(), st.booleans()),
    delta=st.one_of(st.floats(0, 0.5), st.sampled_from([-0.1, np.nan, np.inf, 0.0, 1e300])),
    offset=st.sampled_from([0.0, 1e3, 1e6, 1e12, 1e17]),
)(_frame_and_contacts)
