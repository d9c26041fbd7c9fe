"""Desired attitude and thrust from the control force: eqs (27), (28), (32).

The desired body rate of eq (29), ``ω_qd = S⁻¹(R_dᵀ Ṙ_d)`` (``R_dᵀ``: the paper prints
``R_d``), is a filtered finite difference of ``R_d`` on SO(3) (``longline.base.filters.rotrate_step``).
"""

from __future__ import annotations

from longline.base import vec as v
from longline.base.jit import njit


@njit
def desired_rotation(u, b1d):
    """``R_d = [-Ŝ(b3)² b1 / |..|, Ŝ(b3) b1 / |..|, b3]`` with ``b3 = u/|u|`` (eqs 27, 28).

    ``-Ŝ(b3)² b1 / |..|`` is ``b1`` projected onto the plane normal to ``b3``, normalised.
    ``b1d`` is the heading the trajectory asks for (the path direction: "x-vector facing
    forward", Sec. 5). The construction is ``longline.base.vec.rotation_from_z_heading``.
    """
    return v.rotation_from_z_heading(v.normalize(u), b1d)


@njit
def thrust(u, r):
    """``f = u · R e3``, eq (32) [N]."""
    return v.dot(u, v.mat_col(r, 2))
