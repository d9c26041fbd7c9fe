"""A tiny, pure, seeded random number generator that gives the same numbers compiled and
interpreted.

numpy's global generator differs between numba and CPython, and a generator object cannot live
inside the immutable tuples of the core. This is L'Ecuyer's MRG32k3a (L'Ecuyer, "Good
parameters and implementations for combined multiple recursive random number generators",
Operations Research 47(1), 1999) on plain integers: every product is below 2**53 (a multiplier
< 2**21 times a state < 2**32), so int64 arithmetic in numba and Python's unbounded ints give
bit-identical streams. The state is a ``RngState`` NamedTuple of six ints; every draw returns
the new state (no hidden mutation).

- ``rng_init(seed)``: any integer seed (negative too) → a valid state; the six seeds are drawn
  with the Park-Miller minimal-standard LCG (products < 2**47) and 8 outputs are discarded.
- ``rng_uniform(st) -> (st, u)``: ``u`` in the open interval (0, 1), resolution 2**-32.
- ``rng_normal(st) -> (st, z)``: standard normal by Box-Muller (two uniforms, the cosine branch;
  the sine branch is dropped so the state stays a plain tuple). ``math.log/sqrt/cos`` are the
  C library's in both paths, so compiled and interpreted values agree to the last bit or
  within one ulp.
- ``rng_normal3(st, sigma) -> (st, (z0, z1, z2))``: three independent N(0, sigma²).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from longline.base.jit import njit

_M1 = 4294967087
_M2 = 4294944443
_A12 = 1403580
_A13N = 810728
_A21 = 527612
_A23N = 1370589
_NORM = 2.328306549295727688e-10  # 1 / (m1 + 1)
_MINSTD = 2147483647  # 2**31 - 1
_TWO_PI = 2.0 * math.pi


class RngState(NamedTuple):
    """MRG32k3a state: component 1 (s10, s11, s12) < m1, component 2 (s20, s21, s22) < m2."""

    s10: int
    s11: int
    s12: int
    s20: int
    s21: int
    s22: int


@njit
def _mod(a, m):
    r = a % m
    if r < 0:
        r += m
    return r


@njit
def rng_uniform(st):
    """Next uniform in (0, 1) and the new state."""
    p1 = _mod(_A12 * st.s11 - _A13N * st.s10, _M1)
    p2 = _mod(_A21 * st.s22 - _A23N * st.s20, _M2)
    n = RngState(st.s11, st.s12, p1, st.s21, st.s22, p2)
    if p1 > p2:
        u = (p1 - p2) * _NORM
    else:
        u = (p1 - p2 + _M1) * _NORM
    return n, u


@njit
def rng_init(seed):
    """A valid state for any integer ``seed``; different seeds give unrelated streams."""
    x = _mod(seed, _MINSTD - 1) + 1  # 1 .. 2**31 - 1
    vals = [0, 0, 0, 0, 0, 0]
    for i in range(6):
        x = (16807 * x) % _MINSTD
        x = (16807 * x) % _MINSTD
        vals[i] = x  # 1 .. 2**31 - 2: below both moduli and never zero
    st = RngState(vals[0], vals[1], vals[2], vals[3], vals[4], vals[5])
    for _ in range(8):
        st, _u = rng_uniform(st)
    return st


@njit
def rng_normal(st):
    """A standard normal draw (Box-Muller) and the new state."""
    st, u1 = rng_uniform(st)
    st, u2 = rng_uniform(st)
    return st, math.sqrt(-2.0 * math.log(u1)) * math.cos(_TWO_PI * u2)


@njit
def rng_normal3(st, sigma):
    """Three independent normal draws of standard deviation ``sigma``."""
    st, a = rng_normal(st)
    st, b = rng_normal(st)
    st, c = rng_normal(st)
    return st, (sigma * a, sigma * b, sigma * c)
