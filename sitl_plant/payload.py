"""The payload's true mass: the one rule for a mass change (a bucket that dumps water, a parcel
released by the gripper, a mission's mass event). Used by the in-process kernel, the fault
model and the emulated autopilot. Compiled (``longline.base.jit.njit``).

The true mass never goes below ``LOAD_MASS_FLOOR_KG`` (0, reported as 0 kg on the wire). A mass
of exactly 0 is a **full release** (gripper open, issue 12 item 3): on the realistic plant the
load is ``detached`` — no cable force any more; the load falls on its own (gravity) and rests
where it lands (``sitl_plant.realistic``). The paper's plant cannot detach (its taut-cable model
has no load to drop): a full release is refused there before it is flown (``mission.schema``
flyable-mass rule; the companion's ``release-load`` check). Inside its physics the realistic
plant uses at least ``M_MIN_KG`` (it divides by m_l).
"""

from __future__ import annotations

from longline.base.jit import njit

#: The true load mass after any change is at least this [kg].
LOAD_MASS_FLOOR_KG = 0.0
#: The realistic plant's physics uses at least this load mass [kg] (it divides by m_l).
M_MIN_KG = 1e-9


@njit
def apply_mass_change(m_l_kg, delta_kg):
    """The true load mass [kg] after a change of ``delta_kg`` (negative: a drop or release),
    never below ``LOAD_MASS_FLOOR_KG``."""
    return max(m_l_kg + delta_kg, LOAD_MASS_FLOOR_KG)


@njit
def detached(m_l_kg):
    """Is the load gone (a full release: the true mass at the floor)?"""
    return m_l_kg <= LOAD_MASS_FLOOR_KG
