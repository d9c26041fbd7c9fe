"""Frame conversion at the wire: round trips and agreement with the matrix definition."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from longline.base import frames
from longline.base.vec import quat_normalize, quat_to_mat

D = np.diag([1.0, -1.0, -1.0])
finite = st.floats(-1e3, 1e3, allow_nan=False)
vec3 = st.tuples(finite, finite, finite)
unit = st.floats(-1.0, 1.0, allow_nan=False)
quat = st.tuples(unit, unit, unit, unit).filter(lambda q: sum(x * x for x in q) > 1e-3).map(quat_normalize)


@given(vec3)
def test_vectors_round_trip_and_match_D(p):
    assert frames.world_from_ned(frames.ned_from_world(p)) == p
    np.testing.assert_allclose(frames.ned_from_world(p), D @ np.array(p))
    assert frames.flu_from_frd(frames.frd_from_flu(p)) == p


@given(quat)
def test_quaternion_conversion_is_R_ned_frd_equal_D_R_D(q):
    r = np.array(quat_to_mat(q)).reshape(3, 3)
    r_ned = np.array(quat_to_mat(frames.quat_ned_frd_from_world_flu(q))).reshape(3, 3)
    np.testing.assert_allclose(r_ned, D @ r @ D, atol=1e-12)
    assert frames.quat_world_flu_from_ned_frd(frames.quat_ned_frd_from_world_flu(q)) == q


@given(st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1))
@settings(max_examples=200)
def test_euler_round_trip(roll, pitch, yaw):
    r, p, y = frames.euler_from_quat(frames.quat_from_euler(roll, pitch, yaw))
    assert math.isclose(r, roll, abs_tol=1e-9) and math.isclose(p, pitch, abs_tol=1e-9)
    assert math.isclose(y, yaw, abs_tol=1e-9)


def test_level_body_facing_forward_is_level_facing_north():
    """Core x forward/z up with yaw 0 is MAVLink's level attitude facing north (x)."""
    q_ned = frames.quat_ned_frd_from_world_flu((1.0, 0.0, 0.0, 0.0))
    assert q_ned == (1.0, 0.0, -0.0, -0.0)
    # a yaw of +90° (nose to the left, core y) is yaw -90° in NED (nose to the west)
    q = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))
    assert math.isclose(frames.euler_from_quat(frames.quat_ned_frd_from_world_flu(q))[2], -math.pi / 2)


def test_one_geodetic_conversion():
    """Latitude/longitude live in ``longline.base.geodetic`` alone (its round trips:
    tests/foundation/test_geodetic.py); the frames module converts frames, not projections."""
    assert not hasattr(frames, "geodetic_from_ned") and not hasattr(frames, "EARTH_RADIUS_M")
