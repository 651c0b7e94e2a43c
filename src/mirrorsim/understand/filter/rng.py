"""The random numbers of the fused filter step: xoshiro256++ streams and numpy's ziggurat.

Normal deviates come from a per-chunk xoshiro256++ stream (Blackman and Vigna 2021)
seeded through splitmix64 from one 64-bit draw of the caller's Generator per chunk and
step, turned into N(0, 1) by numpy's own 256-layer ziggurat (the algorithm of
``Generator.standard_normal``). Inline in the loop this costs ~3 ns a deviate here,
against ~10 ns for a call into a numpy bit generator (tested for the distribution:
``tests/understand/test_filter_kernels.py``).

Kernels call :func:`xoshiro_seed` once per chunk and :func:`xoshiro_normal` per deviate
(inlined); :func:`stream_normals` draws a stream from Python (for the tests).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["xoshiro_seed", "xoshiro_normal", "stream_normals"]

Array = NDArray[np.float64]

_ZIG_R = 3.6541528853610087963519472518  # the start of the ziggurat's tail


def _ziggurat_tables() -> tuple[NDArray[np.uint64], Array, Array]:
    """``ki, wi, fi`` of the 256-layer ziggurat for 52-bit magnitudes (Marsaglia and Tsang 2000).

    Each layer, and the base with the tail beyond ``r``, has the area ``v`` under
    ``f(x) = exp(-x^2 / 2)``; the tables match numpy's to 1e-13 (numpy rounded ``v``).
    """
    r = _ZIG_R

    def f(x: float) -> float:
        return math.exp(-0.5 * x * x)

    v = r * f(r) + math.sqrt(math.pi / 2.0) * math.erfc(r / math.sqrt(2.0))
    scale = 2.0**52
    ki = np.zeros(256, dtype=np.uint64)
    wi = np.zeros(256)
    fi = np.zeros(256)
    q = v / f(r)
    ki[0] = int(r / q * scale)
    wi[0], wi[255] = q / scale, r / scale
    fi[0], fi[255] = 1.0, f(r)
    dn = tn = r
    for i in range(254, 0, -1):
        dn = math.sqrt(-2.0 * math.log(v / dn + f(dn)))
        ki[i + 1] = int(dn / tn * scale)
        tn = dn
        fi[i] = f(dn)
        wi[i] = dn / scale
    return ki, wi, fi


_ZIG_KI, _ZIG_WI, _ZIG_FI = _ziggurat_tables()
_U64 = np.uint64


@njit(cache=True)
def _splitmix64(z):  # pragma: no cover - compiled
    """The next splitmix64 state and output."""
    z = z + _U64(0x9E3779B97F4A7C15)
    y = (z ^ (z >> _U64(30))) * _U64(0xBF58476D1CE4E5B9)
    y = (y ^ (y >> _U64(27))) * _U64(0x94D049BB133111EB)
    return z, y ^ (y >> _U64(31))


@njit(cache=True)
def xoshiro_seed(seed):  # pragma: no cover - compiled
    """A xoshiro256++ state from a 64-bit seed (four splitmix64 outputs, as its authors advise)."""
    z, s0 = _splitmix64(_U64(seed))
    z, s1 = _splitmix64(z)
    z, s2 = _splitmix64(z)
    z, s3 = _splitmix64(z)
    return s0, s1, s2, s3


@njit(inline="always")
def _xoshiro_next(s0, s1, s2, s3):  # pragma: no cover - compiled
    """xoshiro256++: ``(output, new state)``."""
    a = s0 + s3
    out = ((a << _U64(23)) | (a >> _U64(41))) + s0
    t = s1 << _U64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = (s3 << _U64(45)) | (s3 >> _U64(19))
    return out, s0, s1, s2, s3


@njit(inline="always")
def _xoshiro_uniform(s0, s1, s2, s3):  # pragma: no cover - compiled
    """A uniform in [0, 1) with 53 random bits."""
    r, s0, s1, s2, s3 = _xoshiro_next(s0, s1, s2, s3)
    return (r >> _U64(11)) * (1.0 / 9007199254740992.0), s0, s1, s2, s3


@njit(inline="always")
def _ziggurat_decode(r):  # pragma: no cover - compiled
    """Layer, 52-bit magnitude and signed candidate of one 64-bit draw (numpy's layout)."""
    idx = r & _U64(0xFF)
    r >>= _U64(8)
    rabs = (r >> _U64(1)) & _U64(0x000FFFFFFFFFFFFF)
    # the sign as a factor: a branch on a random bit mispredicts half the time
    return idx, rabs, rabs * _ZIG_WI[idx] * (1.0 - 2.0 * (r & _U64(1)))


@njit(inline="always")
def xoshiro_normal(s0, s1, s2, s3):  # pragma: no cover - compiled
    """A standard normal deviate by numpy's ziggurat; ``(value, new state)``.

    The common case (98.8 % of draws) inline, the rest in :func:`_xoshiro_normal_rare`.
    """
    r, s0, s1, s2, s3 = _xoshiro_next(s0, s1, s2, s3)
    idx, rabs, x = _ziggurat_decode(r)
    if rabs < _ZIG_KI[idx]:
        return x, s0, s1, s2, s3
    return _xoshiro_normal_rare(idx, rabs, x, s0, s1, s2, s3)


@njit(cache=True)
def _xoshiro_normal_rare(idx, rabs, x, s0, s1, s2, s3):  # pragma: no cover - compiled
    """The ziggurat's tail and wedges for a draw outside its rectangles; redraws on rejection."""
    while True:
        if idx == 0:  # the tail beyond r (Marsaglia 1964)
            while True:
                u1, s0, s1, s2, s3 = _xoshiro_uniform(s0, s1, s2, s3)
                u2, s0, s1, s2, s3 = _xoshiro_uniform(s0, s1, s2, s3)
                xx = -math.log1p(-u1) / _ZIG_R
                yy = -math.log1p(-u2)
                if yy + yy > xx * xx:
                    t = _ZIG_R + xx
                    return (-t if (rabs >> _U64(8)) & _U64(1) else t), s0, s1, s2, s3
        u, s0, s1, s2, s3 = _xoshiro_uniform(s0, s1, s2, s3)
        if (_ZIG_FI[idx - 1] - _ZIG_FI[idx]) * u + _ZIG_FI[idx] < math.exp(-0.5 * x * x):
            return x, s0, s1, s2, s3
        r, s0, s1, s2, s3 = _xoshiro_next(s0, s1, s2, s3)
        idx, rabs, x = _ziggurat_decode(r)
        if rabs < _ZIG_KI[idx]:
            return x, s0, s1, s2, s3


@njit(cache=True)
def stream_normals(seed, n):  # pragma: no cover - compiled
    """``n`` deviates of the stream seeded by ``seed`` (for the tests)."""
    s0, s1, s2, s3 = xoshiro_seed(seed)
    out = np.empty(n)
    for k in range(n):
        out[k], s0, s1, s2, s3 = xoshiro_normal(s0, s1, s2, s3)
    return out
