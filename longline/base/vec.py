"""Pure 3-D geometry shared by the plant and the companion: vectors, 3x3 matrices, quaternions.

Representation (chosen for speed, see docs/design-notes.md):
- a vector is a ``tuple[float, float, float]``;
- a 3x3 matrix is a row-major ``tuple`` of 9 floats ``(r00, r01, r02, r10, ..., r22)``;
- a quaternion is ``(w, x, y, z)`` (Hamilton, scalar first, MAVLink's order) and rotates body
  vectors into the world frame: ``v_world = R(quat) v_body``.

Plain float math on tuples costs ~0.3 us a cross product in the interpreter against ~38 us for
``np.cross`` on 3-vectors, and numba compiles it to straight-line code. No I/O, no numpy.
"""

from __future__ import annotations

import math

from longline.base.jit import njit

Vec3 = tuple[float, float, float]
Mat3 = tuple[float, float, float, float, float, float, float, float, float]
Quat = tuple[float, float, float, float]

E1: Vec3 = (1.0, 0.0, 0.0)
E2: Vec3 = (0.0, 1.0, 0.0)
E3: Vec3 = (0.0, 0.0, 1.0)
I3: Mat3 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@njit
def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit
def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit
def scale(k, a):
    return (k * a[0], k * a[1], k * a[2])


@njit
def axpy(k, a, b):
    """``k a + b``."""
    return (k * a[0] + b[0], k * a[1] + b[1], k * a[2] + b[2])


@njit
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit
def norm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@njit
def clip_norm(a, n_max):
    """``a`` scaled down to length ``n_max`` if longer."""
    n = norm(a)
    if n > n_max:
        return scale(n_max / n, a)
    return a


@njit
def normalize(a):
    n = norm(a)
    return (a[0] / n, a[1] / n, a[2] / n)


@njit
def proj_par(q, a):
    """``q qᵀ a`` (eq 9): component of ``a`` along the unit vector ``q``."""
    return scale(dot(q, a), q)


@njit
def proj_perp(q, a):
    """``(I - q qᵀ) a`` (eq 10) = ``-S(q)² a``: component of ``a`` normal to unit ``q``."""
    return axpy(-dot(q, a), q, a)


@njit
def mat_vec(m, v):
    return (
        m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
        m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
        m[6] * v[0] + m[7] * v[1] + m[8] * v[2],
    )


@njit
def mat_t_vec(m, v):
    """``mᵀ v``."""
    return (
        m[0] * v[0] + m[3] * v[1] + m[6] * v[2],
        m[1] * v[0] + m[4] * v[1] + m[7] * v[2],
        m[2] * v[0] + m[5] * v[1] + m[8] * v[2],
    )


@njit
def mat_col(m, j):
    return (m[j], m[3 + j], m[6 + j])


@njit
def mat_from_cols(c0, c1, c2):
    return (c0[0], c1[0], c2[0], c0[1], c1[1], c2[1], c0[2], c1[2], c2[2])


@njit
def mat_t_mul(a, b):
    """``aᵀ b``."""
    a0 = mat_col(a, 0)
    a1 = mat_col(a, 1)
    a2 = mat_col(a, 2)
    b0 = mat_col(b, 0)
    b1 = mat_col(b, 1)
    b2 = mat_col(b, 2)
    return (
        dot(a0, b0), dot(a0, b1), dot(a0, b2),
        dot(a1, b0), dot(a1, b1), dot(a1, b2),
        dot(a2, b0), dot(a2, b1), dot(a2, b2),
    )  # fmt: skip


@njit
def mat_sub(a, b):
    return (
        a[0] - b[0], a[1] - b[1], a[2] - b[2],
        a[3] - b[3], a[4] - b[4], a[5] - b[5],
        a[6] - b[6], a[7] - b[7], a[8] - b[8],
    )  # fmt: skip


@njit
def mat_frob2(m):
    """Squared Frobenius norm."""
    s = 0.0
    for i in range(9):
        s += m[i] * m[i]
    return s


@njit
def vee_skew_part(m):
    """``S⁻¹(½(m - mᵀ))``: the vector of the skew-symmetric part of ``m`` (exact for skew m)."""
    return (0.5 * (m[7] - m[5]), 0.5 * (m[2] - m[6]), 0.5 * (m[3] - m[1]))


@njit
def quat_mul(a, b):
    return (
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    )


@njit
def quat_normalize(a):
    n = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2] + a[3] * a[3])
    return (a[0] / n, a[1] / n, a[2] / n, a[3] / n)


@njit
def quat_rate(quat, w_body):
    """``d quat / dt = ½ quat ⊗ (0, ω)`` with ``ω`` in the body frame (eq 2 in quaternions)."""
    d = quat_mul(quat, (0.0, w_body[0], w_body[1], w_body[2]))
    return (0.5 * d[0], 0.5 * d[1], 0.5 * d[2], 0.5 * d[3])


@njit
def quat_to_mat(qt):
    """Rotation matrix of a unit quaternion ``(w, x, y, z)``."""
    w, x, y, z = qt[0], qt[1], qt[2], qt[3]
    return (
        1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
        2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
        2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y),
    )  # fmt: skip


@njit
def mat_to_quat(m):
    """Unit quaternion (w >= 0) of a rotation matrix (Shepperd's method, stable everywhere)."""
    tr = m[0] + m[4] + m[8]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x, y, z = 0.25 * s, (m[7] - m[5]) / s, (m[2] - m[6]) / s, (m[3] - m[1]) / s
    elif m[0] > m[4] and m[0] > m[8]:
        s = 2.0 * math.sqrt(1.0 + m[0] - m[4] - m[8])
        w, x, y, z = (m[7] - m[5]) / s, 0.25 * s, (m[1] + m[3]) / s, (m[2] + m[6]) / s
    elif m[4] > m[8]:
        s = 2.0 * math.sqrt(1.0 + m[4] - m[0] - m[8])
        w, x, y, z = (m[2] - m[6]) / s, (m[1] + m[3]) / s, 0.25 * s, (m[5] + m[7]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[8] - m[0] - m[4])
        w, x, y, z = (m[3] - m[1]) / s, (m[2] + m[6]) / s, (m[5] + m[7]) / s, 0.25 * s
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    return quat_normalize((w, x, y, z))


@njit
def rotation_from_z_heading(b3, b1d):
    """The rotation whose z axis is the unit ``b3`` and whose x axis is ``b1d`` projected onto
    the plane normal to ``b3`` (eq 28's construction). If ``b1d`` is parallel to ``b3`` world x,
    then world y, is used instead (one of them is never parallel to ``b3``)."""
    y = cross(b3, b1d)
    n = norm(y)
    if n < 1e-9:
        y = cross(b3, (1.0, 0.0, 0.0))
        n = norm(y)
    if n < 1e-9:
        y = cross(b3, (0.0, 1.0, 0.0))
        n = norm(y)
    y = scale(1.0 / n, y)
    x = cross(y, b3)
    return mat_from_cols(x, y, b3)
