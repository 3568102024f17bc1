"""Procedural textures anchored to surfaces, so every view of a surface sees the same pattern.

Value noise on an integer lattice hashed with integer arithmetic: deterministic for a seed,
vectorised over any array shape, and cheap enough to evaluate for every pixel of a frame.

The arithmetic is the recorded bags' definition: every operation and its float32 rounding
is fixed, so that the same seed gives the same bytes. Speed comes from doing the same
operations in place, from sharing what the four corners of a lattice cell have in common
(``value_noise``) and from hashing a bounded surface's lattice once (``LatticeTables``:
the corner values, and the differences the interpolation takes of them, looked up instead
of hashed for every pixel of every frame), never from reordering or fusing floating-point
steps.

Deliberately not here: what the surfaces are. A caller that knows them (the sensor models)
gives each pixel a group (a surface class with one seed) and each group's extent; a pixel
outside its group's tables makes that octave fall back to hashing, so a wrong extent costs
speed, never bytes.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

F32 = npt.NDArray[np.float32]
U32 = npt.NDArray[np.uint32]
U8 = npt.NDArray[np.uint8]
I32 = npt.NDArray[np.int32]
FloatArray = npt.NDArray[np.float64]

#: The largest table of one octave, in cells of 16 bytes (32 MiB); larger ones are hashed.
MAX_TABLE_CELLS = 1 << 21
#: Groups a table can tell apart (a pixel's group is a uint8; the last value marks padding).
MAX_GROUPS = 255
_PAD = np.uint8(255)

_M1 = np.uint32(0x27D4EB2D)
_M2 = np.uint32(0x165667B1)
_M3 = np.uint32(0x9E3779B1)
_SCALE = np.float32(1.0 / (1 << 24))


def _avalanche(h: U32) -> F32:
    """Finish the hash of the mixed lattice key ``h`` (overwritten) as a value in [0, 1)."""
    tmp = np.empty_like(h)
    with np.errstate(over='ignore'):
        h ^= np.right_shift(h, np.uint32(15), out=tmp)
        h *= np.uint32(0x85EBCA6B)
        h ^= np.right_shift(h, np.uint32(13), out=tmp)
        h *= np.uint32(0xC2B2AE35)
        h ^= np.right_shift(h, np.uint32(16), out=tmp)
        h >>= np.uint32(8)
    out: F32 = np.multiply(h, _SCALE, dtype=np.float32, casting='unsafe')
    return out


def _fade(s: F32) -> F32:
    """The quintic fade ``s^3 (s (6 s - 15) + 10)`` of ``s`` (overwritten), same rounding."""
    inner = s * np.float32(6)
    inner -= np.float32(15)
    inner *= s
    inner += np.float32(10)
    cube = s * s
    cube *= s
    cube *= inner
    return cube


def value_noise(u: F32, v: F32, seed: npt.NDArray[np.uint32]) -> F32:
    """Smooth noise in [-1, 1] with unit lattice spacing; ``seed`` broadcasts against ``u``."""
    u, v = np.broadcast_arrays(u, v)
    fu, fv = np.floor(u), np.floor(v)
    # The lattice keys of a cell's corners: ix * M1 and (ix + 1) * M1 = ix * M1 + M1 (mod 2^32).
    with np.errstate(over='ignore'):
        ku = fu.astype(np.int64).astype(np.uint32)
        ku *= _M1
        kv = fv.astype(np.int64).astype(np.uint32)
        kv *= _M2
        ks = np.multiply(seed, _M3, dtype=np.uint32)
        base = np.bitwise_xor(ku, ks)  # ix, seed part shared by corners a and c
        ku += _M1
        ks ^= ku  # ix + 1, seed part shared by corners b and d
        kv1 = kv + _M2
        a = _avalanche(base ^ kv)
        b = _avalanche(ks ^ kv)
        c = _avalanche(base ^ kv1)
        d = _avalanche(np.bitwise_xor(ks, kv1, out=kv1))
    # Quintic fade: continuous second derivative, so no grid artefacts in gradients.
    su = _fade(np.subtract(u, fu, out=fu))
    sv = _fade(np.subtract(v, fv, out=fv))
    # top = a + (b - a) * su; bottom = c + (d - c) * su; (top + (bottom - top) * sv) * 2 - 1
    b -= a
    b *= su
    b += a
    d -= c
    d *= su
    d += c
    d -= b
    d *= sv
    d += b
    d *= np.float32(2)
    d -= np.float32(1)
    return d


def _lattice_values(iu: npt.NDArray[np.int64], iv: npt.NDArray[np.int64], seed: np.uint32) -> F32:
    """The hashed value in [0, 1) of lattice points ``(iu, iv)`` for one ``seed``, as in
    ``value_noise``: the same key (``iu M1 ^ iv M2 ^ seed M3`` modulo 2^32) and finish."""
    with np.errstate(over='ignore'):
        key = iu.astype(np.uint32) * _M1
        key ^= iv.astype(np.uint32) * _M2
        key ^= np.uint32(seed) * _M3
    return _avalanche(key)


@dataclass(frozen=True)
class _Atlas:
    """One octave's cells: for each lattice cell of each group its corner value ``a`` (at
    ``(iu, iv)``), ``b - a``, ``c`` (at ``(iu, iv + 1)``) and ``d - c``, float32.

    Cells lie in rows of ``cols`` columns. The column axis (``u``, or ``v`` when ``swap``)
    spans the lattice range of all groups; along the other axis each group owns a band of
    rows, between padding rows. A pixel of group ``g`` at band coordinate ``j`` reads row
    ``j + row_offset[g]``, valid where ``row_group`` of that row is ``g``.
    """

    swap: bool
    col0: int
    cols: int
    band_lo: int
    band_hi: int
    row_offset: I32
    row_group: U8
    cells: F32

    def corners(self, iu: I32, iv: I32, group: U8, *, check: bool = True) -> F32 | None:
        """The (..., 4) cells of lattice points ``(iu, iv)``; None if one is not in the table.

        ``check=False`` skips the checks, for points known to be in the table.
        """
        col, band = (iv, iu) if self.swap else (iu, iv)
        if col.size == 0:
            return None
        if check and (int(col.min()) < self.col0 or int(col.max()) >= self.col0 + self.cols):
            return None
        if check and (int(band.min()) < self.band_lo or int(band.max()) > self.band_hi):
            return None
        row = np.take(self.row_offset, group)
        row += band
        if check and not np.array_equal(np.take(self.row_group, row, mode='clip'), group):
            return None
        row *= np.int32(self.cols)
        row += col
        row -= np.int32(self.col0)
        out: F32 = np.take(self.cells, row, axis=0)
        return out


class LatticeTables:
    """The hashed lattice of bounded groups of surfaces, one octave of ``fbm`` at a time.

    Group ``g`` has seed ``seeds[g]`` and covers ``lo[g] <= (u, v) <= hi[g]`` in noise
    units (lattice spacing 1 at the first octave); octave ``k`` is the lattice of
    ``2^k (u, v)`` with seed ``seeds + 101 k``, as ``fbm`` evaluates it. A group with a
    non-finite extent has no cells. Octaves are built on first use (thread-safe); one
    larger than ``MAX_TABLE_CELLS`` is not built, and ``fbm`` hashes it.

    Octave ``k`` holds the lower-left corners ``floor(2^k lo) - 1 .. floor(2^k hi) + 1``
    of each group (the column axis: of all groups). ``2^k u`` is exact in float32, so a
    point whose corner at octave ``K`` lies in that range has ``2^k u`` within one cell of
    ``[2^k lo, 2^k hi]`` for every ``k < K``: its corners there are in the table too, on
    each axis the table spans the same way (``fbm`` relies on this).
    """

    def __init__(self, seeds: U32, lo: FloatArray, hi: FloatArray, octaves: int) -> None:
        if len(seeds) > MAX_GROUPS:
            msg = f'at most {MAX_GROUPS} groups, got {len(seeds)}'
            raise ValueError(msg)
        self.seeds = np.asarray(seeds, dtype=np.uint32)
        self.lo = np.asarray(lo, dtype=np.float64).reshape(-1, 2)
        self.hi = np.asarray(hi, dtype=np.float64).reshape(-1, 2)
        self._atlases: list[_Atlas | None] = []
        self._built = 0
        self._octaves = octaves
        self._lock = threading.Lock()

    def atlas(self, k: int) -> _Atlas | None:
        """Octave ``k``'s cells (built now if they were not), None if too large."""
        if k >= self._octaves:
            return None
        with self._lock:
            while self._built <= k:
                self._atlases.append(self._build(self._built))
                self._built += 1
        return self._atlases[k]

    def _build(self, k: int) -> _Atlas | None:
        scale = float(2**k)
        have = np.all(np.isfinite(self.lo) & np.isfinite(self.hi), axis=1)
        if not np.any(have):
            return None
        # Lattice corners a pixel of the group may use, one cell of margin each side.
        first = np.floor(self.lo[have] * scale).astype(np.int64) - 1
        last = np.floor(self.hi[have] * scale).astype(np.int64) + 1
        size = last - first + 1
        # The column axis is the one whose full span costs fewer cells.
        span = last.max(axis=0) - first.min(axis=0) + 1
        cost = (span[0] * size[:, 1].sum(), span[1] * size[:, 0].sum())
        swap = cost[1] < cost[0]
        c_axis, b_axis = (1, 0) if swap else (0, 1)
        col0, cols = int(first[:, c_axis].min()), int(span[c_axis])
        rows = int(size[:, b_axis].sum()) + 2  # a padding row before and after
        if rows * cols > MAX_TABLE_CELLS or int(last.max()) >= 2**30 or int(first.min()) < -(2**30):
            return None
        cells = np.zeros((rows, cols, 4), dtype=np.float32)
        row_group = np.full(rows, _PAD, dtype=np.uint8)
        row_offset = np.zeros(256, dtype=np.int32)
        col_pts = np.arange(col0, col0 + cols + 1, dtype=np.int64)
        seeds = self.seeds + np.uint32(101 * k)
        row = 1
        for g, f, n in zip(np.flatnonzero(have), first, size, strict=True):
            band_pts = np.arange(f[b_axis], f[b_axis] + n[b_axis] + 1, dtype=np.int64)
            if swap:  # columns along v, band along u
                iu, iv = np.meshgrid(band_pts, col_pts, indexing='ij')
            else:
                iv, iu = np.meshgrid(band_pts, col_pts, indexing='ij')
            h = _lattice_values(iu, iv, seeds[g])  # [band, column]
            # Per cell: a, b (u + 1), c (v + 1), d (u + 1, v + 1), whichever axis is which.
            a = h[:-1, :-1]
            b, c = (h[1:, :-1], h[:-1, 1:]) if swap else (h[:-1, 1:], h[1:, :-1])
            d = h[1:, 1:]
            band = cells[row : row + n[b_axis]]
            band[..., 0] = a
            np.subtract(b, a, out=band[..., 1])
            band[..., 2] = c
            np.subtract(d, c, out=band[..., 3])
            row_group[row : row + n[b_axis]] = g
            row_offset[g] = row - f[b_axis]
            row += n[b_axis]
        return _Atlas(
            swap=bool(swap),
            col0=col0,
            cols=cols,
            band_lo=int(first[:, b_axis].min()),
            band_hi=int(last[:, b_axis].max()),
            row_offset=row_offset,
            row_group=row_group,
            cells=cells.reshape(-1, 4),
        )


def _table_noise(u: F32, v: F32, group: U8, atlas: _Atlas, *, check: bool = True) -> F32 | None:
    """``value_noise`` of ``(u, v)`` from ``atlas``; None where a pixel is not in it
    (``check=False``: every pixel is known to be in it)."""
    u, v = np.broadcast_arrays(u, v)
    fu, fv = np.floor(u), np.floor(v)
    with np.errstate(invalid='ignore'):  # NaN or out of range: caught by the bounds
        iu, iv = fu.astype(np.int32), fv.astype(np.int32)
    q = atlas.corners(iu, iv, group, check=check)
    if q is None:
        return None
    su = _fade(np.subtract(u, fu, out=fu))
    sv = _fade(np.subtract(v, fv, out=fv))
    # top = a + (b - a) * su; bottom = c + (d - c) * su; (top + (bottom - top) * sv) * 2 - 1
    top = np.multiply(q[..., 1], su)
    top += q[..., 0]
    out = np.multiply(q[..., 3], su, out=su)
    out += q[..., 2]
    out -= top
    out *= sv
    out += top
    out *= np.float32(2)
    out -= np.float32(1)
    return out


def fbm(
    u: F32,
    v: F32,
    seed: npt.NDArray[np.uint32],
    *,
    octaves: int = 4,
    lattice: LatticeTables | None = None,
    group: U8 | None = None,
) -> F32:
    """Fractal noise (sum of octaves, each half the size and amplitude), roughly in [-1, 1].

    With ``lattice`` and ``group`` (each pixel's group in it, ``seed`` being that group's
    seed), octaves are interpolated from the tables where every pixel lies in them: the
    same bytes as hashing.
    """
    atlases = [None if lattice is None else lattice.atlas(k) for k in range(octaves)]
    finest: F32 | None = None
    finest_swap: bool | None = None
    last = atlases[-1] if atlases else None
    if last is not None and group is not None:
        # The finest octave first, checked: a pixel in its group's cells there is in them
        # at every coarser octave laid out the same way (``LatticeTables``), unchecked.
        f = 2.0 ** (octaves - 1)
        uk, vk = (u, v) if octaves == 1 else (u * f, v * f)
        finest = _table_noise(uk, vk, group, last)
        finest_swap = last.swap if finest is not None else None
    total: F32 | None = None
    amp, freq, norm = 1.0, 1.0, 0.0
    for k in range(octaves):
        atlas = atlases[k]
        if k == octaves - 1 and finest is not None:
            noise: F32 | None = finest
        else:
            # The first octave's factors are 1 (and its sum starts from 0): exact, skipped.
            uk, vk = (u, v) if k == 0 else (u * freq, v * freq)
            noise = None
            # (The finest octave is not tried again where its check failed.)
            if atlas is not None and group is not None and (k < octaves - 1 or last is None):
                known = finest_swap is not None and atlas.swap == finest_swap
                noise = _table_noise(uk, vk, group, atlas, check=not known)
        if noise is None:
            noise = value_noise(uk, vk, seed if k == 0 else seed + np.uint32(101 * k))
        if k == 0:  # noise is a new array (never -0.0, so 0 + noise is noise)
            total = noise
        else:
            noise *= np.float32(amp)
            total += noise  # type: ignore[operator]
        norm += amp
        amp *= 0.5
        freq *= 2.0
    if total is None:
        total = np.zeros(np.broadcast(u, v).shape, dtype=np.float32)
    total /= np.float32(norm)
    return total
