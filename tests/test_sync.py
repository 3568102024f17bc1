"""Association of thermal (master) and depth stamps: one-to-one, streaming, robust."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from thermbench.sync import StreamAssociator, associate


def test_equal_rates_pair_every_frame_within_max_dt() -> None:
    master = [0.0, 0.033, 0.066, 0.1]
    other = [0.005, 0.040, 0.070, 0.108]
    assert associate(master, other, max_dt=0.02) == [0, 1, 2, 3]


def test_a_frame_beyond_max_dt_is_left_without_partner() -> None:
    assert associate([0.0, 1.0], [0.05, 1.01], max_dt=0.02) == [None, 1]


def test_half_rate_depth_pairs_one_to_one_with_the_nearest_thermal_frame() -> None:
    thermal = [i / 30 for i in range(30)]
    depth = [i / 15 + 0.004 for i in range(15)]
    got = associate(thermal, depth, max_dt=0.02)
    assert [g for g in got if g is not None] == list(range(15))
    assert got[0::2] == list(range(15))


def test_no_depth_frame_is_used_twice() -> None:
    # Both thermal frames are within max_dt of the single depth frame; the closer wins.
    assert associate([0.0, 0.03], [0.017], max_dt=0.02) == [None, 0]


def test_offset_shifts_the_other_clock() -> None:
    assert associate([1.0, 2.0], [0.5, 1.5], max_dt=0.02, offset_s=0.5) == [0, 1]


def test_duplicates_and_out_of_order_stamps_are_counted_not_crashed_on() -> None:
    assoc: StreamAssociator[str, str] = StreamAssociator(max_dt=0.02)
    out = []
    for t, kind in (
        (0.0, 'm'),
        (0.0, 'o'),
        (0.0, 'm'),
        (0.033, 'm'),
        (0.034, 'o'),
        (0.01, 'm'),
        (2.0, 'm'),
        (2.0, 'o'),
        (-5.0, 'm'),
    ):
        out += assoc.push_master(t, f'm{t}') if kind == 'm' else assoc.push_other(t, f'o{t}')
    out += assoc.finish()
    assert assoc.stats.duplicates == 1
    assert assoc.stats.out_of_order >= 1
    stamps = [p.stamp_s for p in out]
    assert stamps == sorted(stamps)
    assert [p.other for p in out if p.other] == ['o0.0', 'o0.034', 'o2.0']


def test_streaming_holds_only_a_few_frames() -> None:
    assoc: StreamAssociator[int, int] = StreamAssociator(max_dt=0.02)
    held = []
    for i in range(3000):
        assoc.push_master(i / 30, i)
        assoc.push_other(i / 30 + 0.003, i)
        held.append(len(assoc._master) + len(assoc._other))
    assert max(held) <= 8


def test_a_silent_depth_stream_does_not_hold_back_thermal_frames() -> None:
    assoc: StreamAssociator[int, int] = StreamAssociator(max_dt=0.02)
    settled = []
    for i in range(300):
        settled += assoc.push_master(i / 30, i)
    assert len(settled) >= 300 - 31  # everything older than the latency horizon
    assert all(p.other is None for p in settled)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(0, 10), max_size=40),
    st.lists(st.floats(0, 10), max_size=40),
    st.floats(0.001, 0.1),
)
def test_pairs_are_mutual_nearest_neighbours_within_max_dt(
    master: list[float], other: list[float], max_dt: float
) -> None:
    master = sorted(set(master))
    other = sorted(set(other))
    got = associate(master, other, max_dt=max_dt)
    used = [g for g in got if g is not None]
    assert len(used) == len(set(used))
    for i, g in enumerate(got):
        if g is None:
            continue
        dt = abs(master[i] - other[g])
        assert dt <= max_dt
        assert dt <= min(abs(master[i] - o) for o in other) + 1e-12
        assert dt <= min(abs(m - other[g]) for m in master) + 1e-12


def test_matches_a_brute_force_mutual_nearest_neighbour() -> None:
    rng = np.random.default_rng(0)
    master = np.sort(rng.uniform(0, 5, 150)).tolist()
    other = np.sort(rng.uniform(0, 5, 70)).tolist()
    expect: list[int | None] = []
    for t in master:
        j = int(np.argmin([abs(o - t) for o in other]))
        back = int(np.argmin([abs(m - other[j]) for m in master]))
        ok = abs(other[j] - t) <= 0.02 and master[back] == t
        expect.append(j if ok else None)
    assert associate(master, other, max_dt=0.02) == expect
    pytest.importorskip('hypothesis')
