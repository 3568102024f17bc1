"""Procedural textures anchored to surfaces, so every view of a surface sees the same pattern.

Value noise on an integer lattice hashed with integer arithmetic: deterministic for a seed,
vectorised over any array shape, and cheap enough to evaluate for every pixel of a frame.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

F32 = npt.NDArray[np.float32]

_M1 = np.uint32(0x27D4EB2D)
_M2 = np.uint32(0x165667B1)
_M3 = np.uint32(0x9E3779B1)


def _hash(
    ix: npt.NDArray[np.int64], iy: npt.NDArray[np.int64], seed: npt.NDArray[np.uint32]
) -> F32:
    """A uniform value in [0, 1) for each lattice point (integer avalanche hash)."""
    with np.errstate(over='ignore'):
        h = ix.astype(np.uint32) * _M1 ^ iy.astype(np.uint32) * _M2 ^ seed * _M3
        h ^= h >> np.uint32(15)
        h *= np.uint32(0x85EBCA6B)
        h ^= h >> np.uint32(13)
        h *= np.uint32(0xC2B2AE35)
        h ^= h >> np.uint32(16)
    out: F32 = (h >> np.uint32(8)).astype(np.float32) * np.float32(1.0 / (1 << 24))
    return out


def value_noise(u: F32, v: F32, seed: npt.NDArray[np.uint32]) -> F32:
    """Smooth noise in [-1, 1] with unit lattice spacing; ``seed`` broadcasts against ``u``."""
    fu, fv = np.floor(u), np.floor(v)
    iu, iv = fu.astype(np.int64), fv.astype(np.int64)
    su, sv = u - fu, v - fv
    # Quintic fade: continuous second derivative, so no grid artefacts in gradients.
    su = su * su * su * (su * (su * 6 - 15) + 10)
    sv = sv * sv * sv * (sv * (sv * 6 - 15) + 10)
    a = _hash(iu, iv, seed)
    b = _hash(iu + 1, iv, seed)
    c = _hash(iu, iv + 1, seed)
    d = _hash(iu + 1, iv + 1, seed)
    top = a + (b - a) * su
    bottom = c + (d - c) * su
    return (top + (bottom - top) * sv) * 2 - 1


def fbm(u: F32, v: F32, seed: npt.NDArray[np.uint32], *, octaves: int = 4) -> F32:
    """Fractal noise (sum of octaves, each half the size and amplitude), roughly in [-1, 1]."""
    total = np.zeros(np.broadcast(u, v).shape, dtype=np.float32)
    amp, freq, norm = 1.0, 1.0, 0.0
    for k in range(octaves):
        total += np.float32(amp) * value_noise(u * freq, v * freq, seed + np.uint32(101 * k))
        norm += amp
        amp *= 0.5
        freq *= 2.0
    return total / np.float32(norm)
