"""The simulator's bytes: the same options and seed give the messages they gave before.

Models are trained on simulated recordings and the examples in ``examples/data`` are
simulated: a change to what ``thermbench simulate`` writes for a seed must be a deliberate
version bump with the examples regenerated, never a side effect of making it faster.
The digests below were recorded before the render loop was optimised (issue 19) and pin
every message (topic, receive time, serialised bytes) of each scenario.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from thermbench.sim import SimOptions, simulate
from thermbench.sim.sensors import _gamma_direct, _gamma_encode
from thermbench.sim.texture import LatticeTables, _table_noise, fbm, value_noise

SMALL = {'duration_s': 1.0, 'thermal_size': (160, 128), 'seed': 0}
LENS = ('plumb_bob', (0.1, -0.05, 0.001, 0.0, 0.0))

DIGESTS = [
    ('bright_line', None, '5e6b1572f3d1a5140c64069c456f8beae20e34ecb59f1b843a37fef9d0d3b252'),
    ('dark_circle', None, 'cfa72a32858730d567a19da31bcefffbf308d6f00ba90f01f946c8605ad5b73e'),
    ('uav_corridor', None, '61c63a8605ce5d4f568c1d8dbfcc222930163ee34355c532f98fd1175bc8b244'),
    ('uav_corridor', LENS, '6ce686006bf553a356bf617c9f252acd54d25ca22aafc0b866dc3de18086ea98'),
    ('street_walk', None, '6bbef57cf3da87db206942a04d8f3b18c595b166d447999fbc9c2235e997fbd2'),
]  # fmt: skip


def message_digest(path: Path) -> str:
    """sha256 over every message's topic, receive time and serialised bytes, in bag order."""
    h = hashlib.sha256()
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for conn, log_ns, raw in reader.messages():
            h.update(f'{conn.topic} {conn.msgtype} {log_ns} {len(raw)}\n'.encode())
            h.update(raw)
    return h.hexdigest()


@pytest.mark.parametrize(
    ('scenario', 'lens', 'digest'),
    DIGESTS,
    ids=[f'{name}{"-lens" if lens else ""}' for name, lens, _ in DIGESTS],
)
def test_simulated_messages_are_the_recorded_bytes_for_the_seed(
    tmp_path: Path, scenario: str, lens: tuple[str, tuple[float, ...]] | None, digest: str
) -> None:
    out = tmp_path / 'sim.bag'
    simulate(out, SimOptions(scenario, depth_lens=lens, **SMALL), fmt='ros1')  # type: ignore[arg-type]
    assert message_digest(out) == digest, (
        f'simulate {scenario} wrote other bytes for seed 0: a change of the simulated output '
        'is a version bump with examples/data regenerated, not a side effect'
    )


def _value_noise_reference(u: np.ndarray, v: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """Value noise written out plainly: one hash per corner, no shared or in-place steps."""

    def hash01(ix: np.ndarray, iy: np.ndarray) -> np.ndarray:
        with np.errstate(over='ignore'):
            h = (
                ix.astype(np.uint32) * np.uint32(0x27D4EB2D)
                ^ iy.astype(np.uint32) * np.uint32(0x165667B1)
                ^ seed * np.uint32(0x9E3779B1)
            )
            h ^= h >> np.uint32(15)
            h *= np.uint32(0x85EBCA6B)
            h ^= h >> np.uint32(13)
            h *= np.uint32(0xC2B2AE35)
            h ^= h >> np.uint32(16)
        return (h >> np.uint32(8)).astype(np.float32) * np.float32(1.0 / (1 << 24))

    fu, fv = np.floor(u), np.floor(v)
    iu, iv = fu.astype(np.int64), fv.astype(np.int64)
    su, sv = u - fu, v - fv
    su = su * su * su * (su * (su * 6 - 15) + 10)
    sv = sv * sv * sv * (sv * (sv * 6 - 15) + 10)
    a, b = hash01(iu, iv), hash01(iu + 1, iv)
    c, d = hash01(iu, iv + 1), hash01(iu + 1, iv + 1)
    top = a + (b - a) * su
    bottom = c + (d - c) * su
    out: np.ndarray = (top + (bottom - top) * sv) * 2 - 1
    return out


def test_value_noise_is_bit_identical_to_the_plain_formula() -> None:
    rng = np.random.default_rng(5)
    for spread in (3.0, 400.0, 2e6):  # small, typical and far lattice coordinates
        u = (rng.standard_normal((70, 90)) * spread).astype(np.float32)
        v = (rng.standard_normal((70, 90)) * spread).astype(np.float32)
        seed = rng.integers(0, 2**32, (70, 90), dtype=np.uint64).astype(np.uint32)
        got = value_noise(u, v, seed)
        assert got.dtype == np.float32
        np.testing.assert_array_equal(
            got.view(np.uint32), _value_noise_reference(u, v, seed).view(np.uint32)
        )


def test_fbm_is_the_sum_of_its_octaves_in_float32() -> None:
    rng = np.random.default_rng(6)
    u = (rng.random((40, 50)) * 30).astype(np.float32)
    v = (rng.random((40, 50)) * 30).astype(np.float32)
    seed = np.full((40, 50), 77, dtype=np.uint32)
    total = np.zeros(u.shape, dtype=np.float32)
    for k, (amp, freq) in enumerate(((1.0, 1.0), (0.5, 2.0), (0.25, 4.0))):
        total += np.float32(amp) * _value_noise_reference(
            u * freq, v * freq, seed + np.uint32(101 * k)
        )
    expected = total / np.float32(1.75)
    np.testing.assert_array_equal(
        fbm(u, v, seed, octaves=3).view(np.uint32), expected.view(np.uint32)
    )


def test_gamma_tables_give_the_formula_for_every_float_in_dense_ranges() -> None:
    """Every float32 around the darkest steps, around 0.5 and just below 1, and random ones."""
    starts = (0, 0x35000000, 0x36000000, 0x37000000, 0x3F000000, 0x3F7E0000)
    bits = np.concatenate([np.arange(lo, lo + (1 << 17), dtype=np.uint32) for lo in starts])
    bits = np.append(bits, np.uint32(0x3F800000))  # 1.0
    linear = np.concatenate(
        [bits.view(np.float32), np.random.default_rng(7).random(300_000, dtype=np.float32)]
    )
    np.testing.assert_array_equal(_gamma_encode(linear), _gamma_direct(linear))


def test_gamma_of_values_outside_the_tables_still_follows_the_formula() -> None:
    linear = np.array([0.25, -0.0, np.nan, 1.0], dtype=np.float32)
    with np.errstate(invalid='ignore'):
        np.testing.assert_array_equal(_gamma_encode(linear), _gamma_direct(linear))


@pytest.mark.parametrize(
    ('lo', 'hi', 'swap'),
    [
        # Side by side along v: the columns run along u, each group a band of v.
        ([[-3.0, 0.0], [10.0, 40.0]], [[40.0, 6.0], [52.0, 43.0]], False),
        # Side by side along u: the columns run along v.
        ([[-3.0, -20.0], [100.0, -18.0]], [[2.0, 30.0], [104.0, 25.0]], True),
    ],
)
def test_lattice_tables_interpolate_the_hashed_noise_bit_for_bit(
    lo: list[list[float]], hi: list[list[float]], swap: bool
) -> None:
    rng = np.random.default_rng(8)
    seeds = np.array([5, 2**32 - 3, 77], dtype=np.uint32)  # the last group has no surface
    lo_g, hi_g = np.array([*lo, [np.nan, np.nan]]), np.array([*hi, [np.nan, np.nan]])
    tables = LatticeTables(seeds, lo_g, hi_g, octaves=3)
    group = rng.integers(0, 2, (60, 70)).astype(np.uint8)
    u = rng.uniform(lo_g[group, 0], hi_g[group, 0]).astype(np.float32)
    v = rng.uniform(lo_g[group, 1], hi_g[group, 1]).astype(np.float32)
    for k in range(3):
        atlas = tables.atlas(k)
        assert atlas is not None
        assert atlas.swap == swap
        f = np.float32(2**k)
        got = _table_noise(u * f, v * f, group, atlas)
        assert got is not None, f'octave {k}: a pixel inside its extent was not in the table'
        want = value_noise(u * f, v * f, seeds[group] + np.uint32(101 * k))
        np.testing.assert_array_equal(got.view(np.uint32), want.view(np.uint32))
    # fbm checks the finest octave only and reads the coarser ones unchecked.
    got = fbm(u, v, seeds[group], octaves=3, lattice=tables, group=group)
    want = fbm(u, v, seeds[group], octaves=3)
    np.testing.assert_array_equal(got.view(np.uint32), want.view(np.uint32))


def test_fbm_hashes_an_octave_whose_pixels_leave_the_tables() -> None:
    rng = np.random.default_rng(9)
    seeds = np.array([11, 12], dtype=np.uint32)
    tables = LatticeTables(seeds, np.array([[0.0, 0.0]] * 2), np.array([[8.0, 8.0]] * 2), 3)
    group = rng.integers(0, 2, (40, 50)).astype(np.uint8)
    u = (rng.random((40, 50)) * 8).astype(np.float32)
    v = (rng.random((40, 50)) * 8).astype(np.float32)
    u[3, 4] = 300.0  # outside its group's extent
    v[5, 6] = np.nan  # and a value no table holds
    assert _table_noise(u, v, group, tables.atlas(0)) is None  # type: ignore[arg-type]
    group[0, 0] = 2  # a group the tables do not have
    u[3, 4], v[5, 6] = 1.0, 1.0
    assert _table_noise(u, v, group, tables.atlas(0)) is None  # type: ignore[arg-type]
    group[0, 0] = 1
    assert _table_noise(u, v, group, tables.atlas(0)) is not None  # type: ignore[arg-type]
    u[3, 4], v[5, 6] = 300.0, np.nan
    with np.errstate(invalid='ignore'):
        got = fbm(u, v, seeds[group], octaves=3, lattice=tables, group=group)
        want = fbm(u, v, seeds[group], octaves=3)
    np.testing.assert_array_equal(got.view(np.uint32), want.view(np.uint32))
