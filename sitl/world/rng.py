"""Counter-based random numbers: sample k of stream s is a pure function of (seed, s, k).

No generator state to carry or split: a run draws the same numbers whichever thread,
process or Dask worker runs it, in whatever order, and a batch row never depends on
its neighbours. The hash is SplitMix64's finaliser (Steele, Lea & Flood 2014, "Fast
splittable pseudorandom number generators", OOPSLA; the constants of Java's
SplittableRandom), applied twice so that seed, stream and counter are all mixed; the
normals are Box-Muller pairs (Box & Muller 1958).
"""

from __future__ import annotations

import math

import numpy as np

from quadlink.jit import inline_kernel, kernel

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_TWO_POW_MINUS_53 = 1.0 / 9007199254740992.0

# Streams: each random quantity of the world draws from its own.
STREAM_TURBULENCE = 1
STREAM_IMU = 2
STREAM_BARO = 3
STREAM_GPS = 4
STREAM_BIAS = 5
STREAM_PARAMS = 6


@inline_kernel
def _finalise(z: np.uint64) -> np.uint64:
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


@inline_kernel
def random_bits(key: np.uint64, stream: int, k: int) -> np.uint64:
    """64 random bits, sample ``k`` of ``stream`` under ``key`` (``seed_key(seed)``)."""
    z = _finalise(np.uint64(key) + _GOLDEN * np.uint64(stream))
    return _finalise(z ^ (_GOLDEN * np.uint64(k + 1)))


@inline_kernel
def uniform(key: np.uint64, stream: int, k: int) -> float:
    """A uniform sample in (0, 1): never 0, so log() is safe."""
    return (float(random_bits(key, stream, k) >> np.uint64(11)) + 0.5) * _TWO_POW_MINUS_53


@inline_kernel
def normal_pair(key: np.uint64, stream: int, k: int) -> tuple[float, float]:
    """Two independent N(0, 1) samples, pair ``k`` of ``stream`` (Box-Muller)."""
    r = math.sqrt(-2.0 * math.log(uniform(key, stream, 2 * k)))
    angle = 2.0 * math.pi * uniform(key, stream, 2 * k + 1)
    return r * math.cos(angle), r * math.sin(angle)


@inline_kernel
def seed_key(seed_hi: float, seed_lo: float) -> np.uint64:
    """The 64-bit key of a seed stored as two exact 32-bit halves in a float64 array."""
    return _finalise((np.uint64(seed_hi) << np.uint64(32)) | np.uint64(seed_lo))


def split_seed(seed: int) -> tuple[float, float]:
    """A non-negative seed < 2**64 as two float64 halves (each exact)."""
    seed = int(seed)
    if not 0 <= seed < 2**64:
        raise ValueError(f"a seed must be in [0, 2**64), got {seed}")
    return float(seed >> 32), float(seed & 0xFFFFFFFF)


@kernel
def _uniforms(seed_hi: float, seed_lo: float, stream: int, out: np.ndarray) -> None:
    key = seed_key(seed_hi, seed_lo)  # made here: a key >= 2**63 cannot cross into Python
    for i in range(out.shape[0]):
        out[i] = uniform(key, stream, i)


@kernel
def _normals(seed_hi: float, seed_lo: float, stream: int, out: np.ndarray) -> None:
    key = seed_key(seed_hi, seed_lo)
    for i in range(out.shape[0] // 2):
        out[2 * i], out[2 * i + 1] = normal_pair(key, stream, i)


def uniforms(seed: int, stream: int, n: int) -> np.ndarray:
    """The first ``n`` uniforms of ``stream`` for ``seed`` (for set-up code and tests)."""
    out = np.empty(n)
    _uniforms(*split_seed(seed), stream, out)
    return out


def normals(seed: int, stream: int, n: int) -> np.ndarray:
    """The first ``n`` (rounded up to even) normals of ``stream`` for ``seed``."""
    out = np.empty(n + (n % 2))
    _normals(*split_seed(seed), stream, out)
    return out[:n]
