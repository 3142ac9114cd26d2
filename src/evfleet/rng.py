"""Seeded random streams: one SeedSequence per run, one named stream per consumer.

Numpy `Generator`s serve vectorised code; compiled (numba) kernels draw from a small xoshiro256**
state (a uint64[4] array) seeded from the same stream, so a kernel's randomness is reproducible and
independent of every other stream. No global RNG is ever touched.
"""

from __future__ import annotations

import zlib

import numba as nb
import numpy as np

from evfleet.arrays import U64

#: Stream names in spawn order; append new names at the end so existing streams keep their seeds.
STREAMS = ("demand", "traffic", "fleet", "policy", "battery", "dispatch", "rl", "noise")


def stream(seed: int, name: str) -> np.random.Generator:
    """Return the Generator for stream `name` of run `seed` (stable across processes).

    >>> float(stream(0, "demand").random()) == float(stream(0, "demand").random())
    True
    """
    key = STREAMS.index(name) if name in STREAMS else 1000 + zlib.crc32(name.encode())
    return np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(key,)))


def kernel_state(gen: np.random.Generator) -> U64:
    """Seed a xoshiro256** state (uint64[4], never all zero) from a Generator."""
    s = gen.integers(1, 2**63, size=4, dtype=np.uint64)
    return s


@nb.njit(cache=True, inline="always")
def _rotl(x: np.uint64, k: int) -> np.uint64:
    return (x << np.uint64(k)) | (x >> np.uint64(64 - k))


@nb.njit(cache=True)
def next_u64(s: U64) -> np.uint64:
    """Advance xoshiro256** state `s` in place and return 64 random bits."""
    result = _rotl(s[1] * np.uint64(5), 7) * np.uint64(9)
    t = s[1] << np.uint64(17)
    s[2] ^= s[0]
    s[3] ^= s[1]
    s[1] ^= s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s[3] = _rotl(s[3], 45)
    return result


@nb.njit(cache=True)
def next_double(s: U64) -> float:
    """Uniform float in [0, 1) from state `s` (53 random bits)."""
    return float(next_u64(s) >> np.uint64(11)) * (1.0 / 9007199254740992.0)
