"""Counter-based random numbers: every draw is a pure function of (seed, stream, entity, time).

Common random numbers need more than one seeded stream per component: a stream
consumed in an order that depends on what a planner did (fading drawn for the
*served* links, in served order) hands different numbers to the same user as
soon as two planners serve different sets. Here no stream is ever consumed.
A draw is the Philox4x64-10 block cipher (Salmon et al., SC'11; the bit
generator behind ``numpy.random.Philox``) applied to a counter that *names*
it::

    counter = (entity, sub, time, stream << 32 | slot)     key = f(seed)

``entity`` is a user (or hotspot) id, ``sub`` a second id (a UAV for a link, an
attempt number for rejection sampling), ``time`` a tick or epoch index and
``slot`` tells apart the draws one entity needs at one time. The key is
``SeedSequence(seed).generate_state(2, uint64)``. One block gives four 64-bit
words, so four uniforms (53-bit, in [0, 1)) or four standard normals
(Box–Muller on pairs). Draws are computed by a compiled (numba) loop;
:func:`philox4x64` is the same cipher in plain numpy, kept as its reference.
Both are bit-identical to ``numpy.random.Philox(counter=c - 1,
key=key).random_raw(4)`` (numpy steps its counter before each block), which
``tests/unit/test_crn.py`` checks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

U64 = NDArray[np.uint64]
FloatArray = NDArray[np.float64]

_M0 = np.uint64(0xD2E7470EE14C6C93)
_M1 = np.uint64(0xCA5A826395121157)
_W0 = 0x9E3779B97F4A7C15
_W1 = 0xBB67AE8584CAA73B
_MASK32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_MASK64 = (1 << 64) - 1
ROUNDS = 10

# Stream ids: fixed forever (changing one changes every result drawn from it).
STREAMS: dict[str, int] = {
    "hotspots": 1,
    "placement": 2,
    "kinds": 3,
    "mobility": 4,
    "shadowing": 5,
    "fading": 6,
    "mobility_start": 7,
    "los_state": 8,  # radio.los_state = "statistical": one uniform per (user, UAV, epoch)
}


def _mulhilo(m: np.uint64, x: U64) -> tuple[U64, U64]:
    """(high, low) 64-bit halves of the 128-bit product m·x, with 32-bit partial products."""
    m_lo, m_hi = m & _MASK32, m >> _S32
    x_lo, x_hi = x & _MASK32, x >> _S32
    ll = m_lo * x_lo
    lh = m_lo * x_hi
    hl = m_hi * x_lo
    hh = m_hi * x_hi
    mid = (ll >> _S32) + (lh & _MASK32) + (hl & _MASK32)
    hi = hh + (lh >> _S32) + (hl >> _S32) + (mid >> _S32)
    return hi, m * x


def philox4x64(counter: U64, key: tuple[int, int]) -> U64:
    """Philox4x64-10 of a (4, n) block of counters under a 128-bit key → (4, n) words."""
    x0, x1, x2, x3 = (np.array(c, dtype=np.uint64) for c in counter)
    k0, k1 = key
    with np.errstate(over="ignore"):
        for r in range(ROUNDS):
            if r:
                k0 = (k0 + _W0) & _MASK64
                k1 = (k1 + _W1) & _MASK64
            hi0, lo0 = _mulhilo(_M0, x0)
            hi1, lo1 = _mulhilo(_M1, x2)
            x0, x1, x2, x3 = hi1 ^ x1 ^ np.uint64(k0), lo1, hi0 ^ x3 ^ np.uint64(k1), lo0
    return np.stack([x0, x1, x2, x3])


@nb.njit(cache=True, nogil=True)
def _mulhilo_nb(m: np.uint64, x: np.uint64) -> tuple[np.uint64, np.uint64]:
    mask, s32 = np.uint64(0xFFFFFFFF), np.uint64(32)
    m_lo, m_hi = m & mask, m >> s32
    x_lo, x_hi = x & mask, x >> s32
    ll, lh, hl, hh = m_lo * x_lo, m_lo * x_hi, m_hi * x_lo, m_hi * x_hi
    mid = (ll >> s32) + (lh & mask) + (hl & mask)
    return hh + (lh >> s32) + (hl >> s32) + (mid >> s32), m * x


@nb.njit(cache=True, nogil=True)
def _philox_nb(ctr: U64, k0: np.uint64, k1: np.uint64, out: U64) -> None:
    """Philox4x64-10 of each column of ``ctr`` (4, n) into the rows of ``out`` (n, 4)."""
    m0, m1 = np.uint64(0xD2E7470EE14C6C93), np.uint64(0xCA5A826395121157)
    w0, w1 = np.uint64(0x9E3779B97F4A7C15), np.uint64(0xBB67AE8584CAA73B)
    for i in range(ctr.shape[1]):
        x0, x1, x2, x3 = ctr[0, i], ctr[1, i], ctr[2, i], ctr[3, i]
        a, b = k0, k1
        for r in range(ROUNDS):
            if r > 0:
                a += w0
                b += w1
            hi0, lo0 = _mulhilo_nb(m0, x0)
            hi1, lo1 = _mulhilo_nb(m1, x2)
            x0, x1, x2, x3 = hi1 ^ x1 ^ a, lo1, hi0 ^ x3 ^ b, lo0
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = x0, x1, x2, x3


def philox4x64_compiled(counter: U64, key: tuple[int, int]) -> U64:
    """:func:`philox4x64` by the compiled loop: (4, n) counters → (n, 4) words."""
    ctr = np.ascontiguousarray(counter, dtype=np.uint64)
    out = np.empty((ctr.shape[1], 4), dtype=np.uint64)
    _philox_nb(ctr, np.uint64(key[0]), np.uint64(key[1]), out)
    return out


def seed_key(seed: int) -> tuple[int, int]:
    """The Philox key of a root seed."""
    k = np.random.SeedSequence(seed).generate_state(2, dtype=np.uint64)
    return int(k[0]), int(k[1])


def _words(value: ArrayLike, n: int) -> U64:
    """Integers (negative ones too, as two's complement) as n uint64 words."""
    a = np.asarray(value, dtype=np.int64)
    return np.broadcast_to(a.astype(np.uint64), (n,))


@dataclass(frozen=True)
class Draws:
    """The random numbers of one run, addressed by (stream, entity, sub, time, slot)."""

    seed: int
    key: tuple[int, int]

    @classmethod
    def of(cls, seed: int) -> Draws:
        return cls(seed, seed_key(seed))

    def raw(
        self, stream: str, entity: ArrayLike, time: ArrayLike = 0, sub: ArrayLike = 0, slot: int = 0
    ) -> U64:
        """(n, 4) random 64-bit words, n the broadcast length of entity, time and sub."""
        n = int(np.broadcast(np.asarray(entity), np.asarray(time), np.asarray(sub)).size)
        if not 0 <= slot < 2**32:
            raise ValueError(f"slot must fit 32 bits (got {slot})")
        tag = np.uint64((STREAMS[stream] << 32) | slot)
        ctr = np.stack([_words(entity, n), _words(sub, n), _words(time, n), np.full(n, tag, np.uint64)])
        return philox4x64_compiled(ctr, self.key)

    def uniform(
        self, stream: str, entity: ArrayLike, time: ArrayLike = 0, sub: ArrayLike = 0, slot: int = 0
    ) -> FloatArray:
        """(n, 4) uniforms in [0, 1), 53 random bits each."""
        bits = self.raw(stream, entity, time, sub, slot) >> np.uint64(11)
        return np.asarray(bits, dtype=np.float64) * (1.0 / 2**53)

    def normal(
        self, stream: str, entity: ArrayLike, time: ArrayLike = 0, sub: ArrayLike = 0, slot: int = 0
    ) -> FloatArray:
        """(n, 4) independent standard normals (Box–Muller on the two pairs of uniforms)."""
        u = self.uniform(stream, entity, time, sub, slot)
        out = np.empty_like(u)
        for a, b in ((0, 1), (2, 3)):
            r = np.sqrt(-2.0 * np.log1p(-u[:, a]))  # 1 − u in (0, 1]: the log is finite
            t = 2.0 * np.pi * u[:, b]
            out[:, a] = r * np.cos(t)
            out[:, b] = r * np.sin(t)
        return out
