"""Desired attitude and thrust from the control force: eqs (27), (28), (32).

The desired body rate of eq (29), ``ω_qd = S⁻¹(R_dᵀ Ṙ_d)`` (``R_dᵀ``: the paper prints
``R_d``), is a filtered finite difference of ``R_d`` on SO(3) (``longline.filters.rotrate_step``).
"""

from __future__ import annotations

from longline import vec as v
from longline.jit import njit


@njit
def desired_rotation(u, b1d):
    """``R_d = [b2 × b3, b3 × b1 / |b3 × b1|, b3]`` with ``b3 = u/|u|`` (eqs 27, 28).

    ``-Ŝ(b3)² b1 / |..|`` is ``b1`` projected onto the plane normal to ``b3``, normalised.
    ``b1d`` is the heading the trajectory asks for (the path direction: "x-vector facing
    forward", Sec. 5). If ``b1d`` is parallel to ``b3`` the projection is undefined and world
    x, then world y, is used instead (one of them is never parallel to ``b3``).
    """
    b3 = v.normalize(u)
    y = v.cross(b3, b1d)
    n = v.norm(y)
    if n < 1e-9:
        y = v.cross(b3, (1.0, 0.0, 0.0))
        n = v.norm(y)
    if n < 1e-9:
        y = v.cross(b3, (0.0, 1.0, 0.0))
        n = v.norm(y)
    y = v.scale(1.0 / n, y)
    x = v.cross(y, b3)
    return v.mat_from_cols(x, y, b3)


@njit
def thrust(u, r):
    """``f = u · R e3``, eq (32) [N]."""
    return v.dot(u, v.mat_col(r, 2))
