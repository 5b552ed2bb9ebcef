"""Random streams drawn inline in numba kernels: xoshiro256** (Blackman & Vigna 2018).

A stream is a 4-word uint64 state array, seeded by `stream_state` from a
`numpy.random.SeedSequence` (so that the stream is a function of the seed and of nothing
else: not of the thread count, the platform or numba's global generator). Drawing is a
handful of integer operations inlined in the caller's loop, a few ns instead of the
~10 ns of a call into numba's global Mersenne Twister.

- `next_u64`: the next 64-bit output (all bits usable: the ``**`` scrambler);
- `uniform`: a double uniform on ``[0, 1)`` on the 2^-53 grid (the top 53 bits, as
  numpy's ``random()``);
- `below`: an integer uniform on ``0 .. n - 1`` exactly (Lemire's multiply-and-shift on
  32-bit words with rejection of the biased low products; ``n < 2^32``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

_U17 = np.uint64(17)
_U45 = np.uint64(45)
_U19 = np.uint64(19)
_U7 = np.uint64(7)
_U57 = np.uint64(57)
_U5 = np.uint64(5)
_U9 = np.uint64(9)
_U11 = np.uint64(11)
_U32 = np.uint64(32)
_U64_32 = np.uint64(1 << 32)
_MASK32 = np.uint64(0xFFFFFFFF)
_INV53 = 1.0 / 9007199254740992.0


def stream_state(seed: Any) -> np.ndarray:
    """The 4-word xoshiro256** state of the stream of ``seed`` (anything that
    `numpy.random.SeedSequence` accepts, or a SeedSequence, which is not advanced)."""
    if isinstance(seed, np.random.SeedSequence):
        ss = np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key)
    else:
        ss = np.random.SeedSequence(seed)
    s = ss.generate_state(4, np.uint64)
    if not s.any():  # the one forbidden state (probability 2^-256)
        s[0] = np.uint64(1)
    return s


@njit(cache=True, inline="always")
def next_u64(s):
    """Advance the state ``s`` (uint64[4]) and return the next output."""
    s1 = s[1]
    x = s1 * _U5
    result = ((x << _U7) | (x >> _U57)) * _U9
    t = s1 << _U17
    s[2] ^= s[0]
    s[3] ^= s1
    s[1] = s1 ^ s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s3 = s[3]
    s[3] = (s3 << _U45) | (s3 >> _U19)
    return result


@njit(cache=True, inline="always")
def uniform(s):
    """A double uniform on [0, 1) (multiples of 2^-53)."""
    return float(next_u64(s) >> _U11) * _INV53


@njit(cache=True, inline="always")
def below(s, n):
    """An integer uniform on 0 .. n - 1 (``0 < n < 2^32``), exactly (Lemire 2019)."""
    un = np.uint64(n)
    m = (next_u64(s) >> _U32) * un
    lo = m & _MASK32
    if lo < un:
        t = (_U64_32 - un) % un
        while lo < t:
            m = (next_u64(s) >> _U32) * un
            lo = m & _MASK32
    return np.int64(m >> _U32)
