"""Property tests of ``longline.base.vec`` against independent numpy formulas.

Every reference here is written from the textbook definition (Rodrigues' formula for a unit
quaternion, the Hamilton product as a 4x4 left-multiplication matrix, ``numpy.cross`` ...), not
from the product code, so a sign or index slip in the tuple arithmetic fails.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from longline.base import vec as v

SET = settings(max_examples=200, deadline=None)

fl = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(fl, fl, fl)
mat9 = st.tuples(*([fl] * 9))


def _unit(t):
    a = np.asarray(t, dtype=float)
    n = np.linalg.norm(a)
    assume(n > 1e-3)
    return a / n


quat4 = st.tuples(fl, fl, fl, fl).map(_unit)
unit3 = vec3.map(_unit)


def S(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def np_rot(qt):
    """Rodrigues form of a unit quaternion: R = I + 2 w S(v) + 2 S(v)²."""
    w, vv = qt[0], np.asarray(qt[1:])
    return np.eye(3) + 2.0 * w * S(vv) + 2.0 * S(vv) @ S(vv)


def np_qmul(a, b):
    """Hamilton product a ⊗ b as L(a) b."""
    w, x, y, z = a
    L = np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])
    return L @ np.asarray(b)


def M(t):
    return np.asarray(t, dtype=float).reshape(3, 3)


def tup(a):
    return tuple(float(x) for x in np.ravel(a))


def axis_angle_quat(axis, angle):
    n = np.asarray(axis) / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * n])


# -- quaternion <-> matrix ------------------------------------------------------------------


@SET
@given(quat4)
def test_quat_to_mat_is_a_rotation_and_matches_rodrigues(qt):
    r = M(v.quat_to_mat(tup(qt)))
    assert np.max(np.abs(r.T @ r - np.eye(3))) < 1e-13
    assert abs(np.linalg.det(r) - 1.0) < 1e-13
    assert np.max(np.abs(r - np_rot(qt))) < 1e-13


@SET
@given(quat4)
def test_quat_to_mat_rotates_body_vectors_into_the_world(qt):
    # v_world = q ⊗ (0, v_body) ⊗ q*
    vb = np.array([0.3, -1.2, 2.0])
    conj = qt * np.array([1.0, -1.0, -1.0, -1.0])
    vw = np_qmul(np_qmul(qt, np.concatenate([[0.0], vb])), conj)[1:]
    assert np.allclose(M(v.quat_to_mat(tup(qt))) @ vb, vw, atol=1e-13)


def _assert_same_rotation_quat(q_in, q_out, tol=1e-12):
    q_out = np.asarray(q_out)
    assert abs(np.linalg.norm(q_out) - 1.0) < 1e-14
    assert q_out[0] >= 0.0
    err = min(np.max(np.abs(q_out - q_in)), np.max(np.abs(q_out + q_in)))
    assert err < tol, (q_in, q_out)


@SET
@given(quat4)
def test_mat_to_quat_round_trip(qt):
    _assert_same_rotation_quat(qt, v.mat_to_quat(v.quat_to_mat(tup(qt))))


@SET
@given(unit3, st.floats(0.0, 1e-3), st.booleans())
def test_mat_to_quat_round_trip_near_half_turn(axis, delta, sign):
    # rotations of π - δ (w = sin(δ/2) ≈ 0), including exactly π; either sign of w
    qt = axis_angle_quat(axis, math.pi - delta)
    if sign:
        qt = -qt
    _assert_same_rotation_quat(qt, v.mat_to_quat(v.quat_to_mat(tup(qt))))


@SET
@given(unit3, st.floats(0.0, 1e-6))
def test_mat_to_quat_round_trip_near_identity(axis, angle):
    qt = axis_angle_quat(axis, angle)
    _assert_same_rotation_quat(qt, v.mat_to_quat(v.quat_to_mat(tup(qt))))


def test_mat_to_quat_of_exact_half_turns_about_the_axes():
    for axis in np.eye(3):
        qt = np.concatenate([[0.0], axis])
        _assert_same_rotation_quat(qt, v.mat_to_quat(tup(np_rot(qt))))
    qt = axis_angle_quat((1.0, 1.0, 1.0), math.pi)
    _assert_same_rotation_quat(qt, v.mat_to_quat(tup(np_rot(qt))))


# -- quaternion product and rate -------------------------------------------------------------


@SET
@given(quat4, quat4)
def test_quat_mul_is_the_hamilton_product_and_composes_rotations(a, b):
    ab = np.asarray(v.quat_mul(tup(a), tup(b)))
    assert np.max(np.abs(ab - np_qmul(a, b))) < 1e-14
    assert np.max(np.abs(M(v.quat_to_mat(tup(ab))) - np_rot(a) @ np_rot(b))) < 1e-13


@SET
@given(quat4, vec3)
def test_quat_rate_is_half_q_times_omega_and_gives_R_S_omega(qt, w):
    dq = np.asarray(v.quat_rate(tup(qt), w))
    assert np.max(np.abs(dq - 0.5 * np_qmul(qt, np.concatenate([[0.0], w])))) < 1e-13
    # tangent to the unit sphere, and R(q)' = R S(ω) (eq 2): quat_to_mat is quadratic, so the
    # central difference along dq is its exact directional derivative
    assert abs(float(np.dot(dq, qt))) < 1e-13
    h = 1e-3
    rp = M(v.quat_to_mat(tup(qt + h * dq)))
    rm = M(v.quat_to_mat(tup(qt - h * dq)))
    rdot = (rp - rm) / (2 * h)
    assert np.max(np.abs(rdot - np_rot(qt) @ S(w))) < 1e-10


@SET
@given(st.tuples(fl, fl, fl, fl))
def test_quat_normalize(qt):
    n = np.linalg.norm(qt)
    assume(n > 1e-6)
    out = np.asarray(v.quat_normalize(qt))
    assert abs(np.linalg.norm(out) - 1.0) < 1e-14
    assert np.allclose(out, np.asarray(qt) / n, atol=1e-15)


# -- vectors and matrices -------------------------------------------------------------------


@SET
@given(vec3, vec3)
def test_cross_dot_add_sub_match_numpy(a, b):
    assert np.allclose(v.cross(a, b), np.cross(a, b), rtol=0, atol=1e-12)
    assert abs(v.dot(a, b) - float(np.dot(a, b))) < 1e-12
    assert np.allclose(v.add(a, b), np.add(a, b), rtol=0, atol=1e-14)
    assert np.allclose(v.sub(a, b), np.subtract(a, b), rtol=0, atol=1e-14)
    assert np.allclose(v.axpy(-1.7, a, b), -1.7 * np.asarray(a) + b, rtol=0, atol=1e-13)
    assert abs(v.norm(a) - float(np.linalg.norm(a))) < 1e-13
    assert np.allclose(S(a) @ b, np.cross(a, b), atol=1e-12)  # the helper S itself


@SET
@given(unit3, vec3)
def test_proj_par_and_proj_perp_are_the_projections_of_eqs_9_10(q, a):
    qqt = np.outer(q, q)
    par = np.asarray(v.proj_par(tup(q), a))
    perp = np.asarray(v.proj_perp(tup(q), a))
    assert np.allclose(par, qqt @ a, rtol=0, atol=1e-12)
    assert np.allclose(perp, (np.eye(3) - qqt) @ a, rtol=0, atol=1e-12)
    assert np.allclose(perp, -S(q) @ S(q) @ a, rtol=0, atol=1e-12)  # = -S(q)² a
    assert np.allclose(par + perp, a, rtol=0, atol=1e-12)
    assert abs(float(np.dot(perp, q))) < 1e-12


@SET
@given(mat9, vec3)
def test_vee_skew_part_matches_numpy(m, a):
    mm = M(m)
    k = 0.5 * (mm - mm.T)
    assert np.allclose(v.vee_skew_part(m), (k[2, 1], k[0, 2], k[1, 0]), rtol=0, atol=1e-13)
    assert np.allclose(v.vee_skew_part(tup(S(a))), a, rtol=0, atol=1e-14)  # S⁻¹(S(a)) = a


@SET
@given(mat9, mat9, vec3)
def test_mat_products_match_numpy(a, b, x):
    assert np.allclose(M(v.mat_t_mul(a, b)), M(a).T @ M(b), rtol=0, atol=1e-11)
    assert np.allclose(v.mat_vec(a, x), M(a) @ x, rtol=0, atol=1e-11)
    assert np.allclose(v.mat_t_vec(a, x), M(a).T @ x, rtol=0, atol=1e-11)
    assert np.allclose(M(v.mat_sub(a, b)), M(a) - M(b), rtol=0, atol=1e-14)
    assert abs(v.mat_frob2(a) - float(np.sum(M(a) ** 2))) < 1e-10
    for j in range(3):
        assert np.allclose(v.mat_col(a, j), M(a)[:, j], rtol=0, atol=0)


@SET
@given(vec3, vec3, vec3)
def test_mat_from_cols_puts_the_vectors_in_columns(c0, c1, c2):
    assert np.array_equal(M(v.mat_from_cols(c0, c1, c2)), np.column_stack([c0, c1, c2]))
