"""The flight envelope: the one rule that calls a flight stable, and aborts one that leaves it.

The paper's stability analysis holds in the domain ``D`` (eq A12): load position error below a
bound ``e_p,max`` and cable configuration error ``Ψ_q = ½|q - q_d|²`` below ``ψ_q < 1``. longline
fixes ``ψ_q`` at ``PSI_Q_MAX`` and takes ``e_p,max`` from the mission
(``sim.stable_max_load_err_m``). Used by the simulator's summary (``stable``), the companion's
safety abort and the fault model's ``diverged``. Compiled, so a kernel may call it too.
"""

from __future__ import annotations

from longline.base.jit import njit

#: Bound ψ_q on the cable configuration error Ψ_q of the domain D (eq A12).
PSI_Q_MAX = 0.5


@njit
def is_within_envelope(psi_q, load_err_m, max_load_err_m):
    """True while ``Ψ_q < PSI_Q_MAX`` and ``|e_p| < max_load_err_m`` (eq A12: strict bounds; a
    NaN anywhere is outside)."""
    return psi_q < PSI_Q_MAX and load_err_m < max_load_err_m
