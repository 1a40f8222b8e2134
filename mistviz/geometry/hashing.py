"""Counter-based random numbers keyed by particle id, so that a particle's
beads and mist cloud are the same in every frame (no flicker in animations).

``u = splitmix64(seed, stream, id, counter...)`` mapped to [0, 1) with 53 bits
(Steele, Lea & Flood 2014, SplitMix64 finaliser). Nothing depends on the frame
or on the order of the particles in the snapshot.
"""

from __future__ import annotations

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


def _mix(z: np.ndarray) -> np.ndarray:
    z = z + _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


def _u64(k) -> np.ndarray:
    return np.asarray(k).astype(np.int64).view(np.uint64)


def hash_u64(seed: int, stream: int, *keys) -> np.ndarray:
    """Hash of ``(seed, stream, keys...)`` broadcast over the key arrays (uint64)."""
    with np.errstate(over="ignore"):
        z = _mix(_u64(seed) ^ _mix(_u64(stream)))
        for k in keys:
            z = _mix(z ^ _u64(k))
    return z


def uniform(seed: int, stream: int, *keys) -> np.ndarray:
    """Uniform numbers in [0, 1) keyed by ``(seed, stream, keys...)``."""
    return (hash_u64(seed, stream, *keys) >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)


def normal(seed: int, stream: int, *keys) -> np.ndarray:
    """Standard normal numbers keyed like :func:`uniform` (Box-Muller)."""
    u1 = uniform(seed, 2 * stream, *keys)
    u2 = uniform(seed, 2 * stream + 1, *keys)
    return np.sqrt(-2.0 * np.log1p(-u1)) * np.cos(2.0 * np.pi * u2)
