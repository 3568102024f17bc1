"""Procedural textures anchored to surfaces, so every view of a surface sees the same pattern.

Value noise on an integer lattice hashed with integer arithmetic: deterministic for a seed,
vectorised over any array shape, and cheap enough to evaluate for every pixel of a frame.

The arithmetic is the recorded bags' definition: every operation and its float32 rounding
is fixed, so that the same seed gives the same bytes. Speed comes from doing the same
operations in place and from sharing what the four corners of a lattice cell have in
common (``value_noise``), never from reordering or fusing floating-point steps.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

F32 = npt.NDArray[np.float32]
U32 = npt.NDArray[np.uint32]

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


def fbm(u: F32, v: F32, seed: npt.NDArray[np.uint32], *, octaves: int = 4) -> F32:
    """Fractal noise (sum of octaves, each half the size and amplitude), roughly in [-1, 1]."""
    shape = np.broadcast(u, v).shape
    total = np.zeros(shape, dtype=np.float32)
    amp, freq, norm = 1.0, 1.0, 0.0
    for k in range(octaves):
        noise = value_noise(u * freq, v * freq, seed + np.uint32(101 * k))
        noise *= np.float32(amp)
        total += noise
        norm += amp
        amp *= 0.5
        freq *= 2.0
    total /= np.float32(norm)
    return total
