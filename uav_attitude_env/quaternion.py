"""Scalar-last unit quaternions, exactly the seed paper's convention.

A quaternion is ``Q = [q; q0] = [x, y, z, w]`` (SciPy's default order). The product is
the paper's eq. (3), the Hamilton product::

    P ⊙ Q = [p0 q + q0 p + p × q ;  p0 q0 − p·q]

``R(Q)`` maps inertial-frame vectors into the body frame (paper, below eq. (3)), so it is
the *transpose* of SciPy's ``Rotation.from_quat(Q).as_matrix()``.

Every public function takes arrays with any leading batch dimensions ``(..., 4)`` /
``(..., 3)`` and broadcasts them. The arithmetic lives in small ``@njit`` kernels that
act on one quaternion; the simulator's compiled hot path calls the very same kernels,
so each formula exists once.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "multiply",
    "conjugate",
    "normalize",
    "rotation_matrix",
    "T_matrix",
    "E_matrix",
    "skew",
    "rotate",
    "error",
    "error_angle",
    "hemisphere",
    "from_rotation_matrix",
    "to_rotation_matrix",
    "from_euler_zyx",
    "to_euler_zyx",
    "exp_rotvec",
    "IDENTITY",
]

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])

# --------------------------------------------------------------------------------------
# Kernels on one quaternion (1-D views, or scalars: ``hamilton``, ``rotate3``). Inlined
# into every compiled caller. In loops over many rows the scalar forms are the fast ones:
# each array a compiled helper takes costs a reference-count update per call.
# --------------------------------------------------------------------------------------


@njit(inline="always", cache=True, error_model="numpy")
def hamilton(px, py, pz, pw, qx, qy, qz, qw):
    """Eq. (3) on scalars: the components of P ⊙ Q."""
    return (
        pw * qx + qw * px + py * qz - pz * qy,
        pw * qy + qw * py + pz * qx - px * qz,
        pw * qz + qw * pz + px * qy - py * qx,
        pw * qw - px * qx - py * qy - pz * qz,
    )


@njit(inline="always", cache=True, error_model="numpy")
def qmul(p, q, out):
    """out = p ⊙ q, eq. (3)."""
    out[0], out[1], out[2], out[3] = hamilton(p[0], p[1], p[2], p[3], q[0], q[1], q[2], q[3])


@njit(inline="always", cache=True, error_model="numpy")
def qconjmul(p, q, out):
    """out = p* ⊙ q (erratum E9: the error of q relative to p)."""
    out[0], out[1], out[2], out[3] = hamilton(-p[0], -p[1], -p[2], p[3], q[0], q[1], q[2], q[3])


@njit(inline="always", cache=True, error_model="numpy")
def rotate3(x, y, z, w, v0, v1, v2):
    """The components of R(q) v on scalars, ``q = [x, y, z, w]``: the inertial-frame
    vector v expressed in the body frame."""
    c = 2.0 * w * w - 1.0
    d = 2.0 * (x * v0 + y * v1 + z * v2)
    # R = (2w²−1)I + 2qqᵀ − 2w S(q)  ⇒  Rv = c v + d q − 2w (q × v)
    return (c * v0 + d * x - 2.0 * w * (y * v2 - z * v1),
            c * v1 + d * y - 2.0 * w * (z * v0 - x * v2),
            c * v2 + d * z - 2.0 * w * (x * v1 - y * v0))


@njit(inline="always", cache=True, error_model="numpy")
def qrot(q, v, out):
    """out = R(q) v: inertial-frame vector v expressed in the body frame."""
    out[0], out[1], out[2] = rotate3(q[0], q[1], q[2], q[3], v[0], v[1], v[2])


@njit(inline="always", cache=True, error_model="numpy")
def qnormalize(q):
    n = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    for k in range(4):
        q[k] /= n


@njit(inline="always", cache=True, error_model="numpy")
def qangle(q):
    """Rotation angle of q in [0, π] (rad), sign-invariant."""
    n = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2])
    return 2.0 * np.arctan2(n, abs(q[3]))


# --------------------------------------------------------------------------------------
# Row kernels (flattened batch) and their broadcasting wrappers.
# --------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def mul_rows(p, q, out):
    for k in range(p.shape[0]):
        qmul(p[k], q[k], out[k])


@njit(cache=True, error_model="numpy")
def conjmul_rows(p, q, out):
    for k in range(p.shape[0]):
        qconjmul(p[k], q[k], out[k])


@njit(cache=True, error_model="numpy")
def rot_rows(q, v, out):
    for k in range(q.shape[0]):
        qrot(q[k], v[k], out[k])


@njit(cache=True, error_model="numpy")
def angle_rows(q, out):
    for k in range(q.shape[0]):
        out[k] = qangle(q[k])


def _as_quat(q: ArrayLike, name: str = "q") -> NDArray[np.float64]:
    a = np.asarray(q, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != 4:
        raise ValueError(f"{name}: expected shape (..., 4) scalar-last quaternions, got {a.shape}")
    return a


def _as_vec(v: ArrayLike, name: str = "v") -> NDArray[np.float64]:
    a = np.asarray(v, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != 3:
        raise ValueError(f"{name}: expected shape (..., 3) vectors, got {a.shape}")
    return a


def _binary(kernel, a: NDArray, b: NDArray, out_last: int) -> NDArray[np.float64]:
    lead = np.broadcast_shapes(a.shape[:-1], b.shape[:-1])
    a2 = np.ascontiguousarray(np.broadcast_to(a, lead + a.shape[-1:])).reshape(-1, a.shape[-1])
    b2 = np.ascontiguousarray(np.broadcast_to(b, lead + b.shape[-1:])).reshape(-1, b.shape[-1])
    out = np.empty((a2.shape[0], out_last))
    kernel(a2, b2, out)
    return out.reshape(lead + (out_last,))


def multiply(p: ArrayLike, q: ArrayLike) -> NDArray[np.float64]:
    """Hamilton product ``p ⊙ q`` (eq. 3), scalar-last, broadcast over leading dims."""
    return _binary(mul_rows, _as_quat(p, "p"), _as_quat(q, "q"), 4)


def conjugate(q: ArrayLike) -> NDArray[np.float64]:
    """``Q* = [−q; q0]``, equal to ``Q⁻¹`` for unit quaternions."""
    a = _as_quat(q).copy()
    a[..., :3] *= -1.0
    return a


def normalize(q: ArrayLike) -> NDArray[np.float64]:
    """Scale to unit norm. Raises ``ValueError`` on a zero or non-finite quaternion."""
    a = _as_quat(q)
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    if not np.all(np.isfinite(n)) or np.any(n < 1e-12):
        raise ValueError("normalize: quaternion with zero or non-finite norm")
    return a / n


def hemisphere(q: ArrayLike) -> NDArray[np.float64]:
    """Return ``±q`` with scalar part ``q0 ≥ 0`` (erratum E21 / A4)."""
    a = _as_quat(q)
    return np.where(a[..., 3:4] < 0.0, -a, a)


def skew(v: ArrayLike) -> NDArray[np.float64]:
    """``S(v)`` with ``S(v) b = v × b``, shape ``(..., 3, 3)``."""
    a = _as_vec(v)
    z = np.zeros(a.shape[:-1])
    x, y, w = a[..., 0], a[..., 1], a[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
    )


def rotation_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """``R(Q) = (2q0²−1)I + 2qqᵀ − 2q0 S(q)``: inertial → body, shape ``(..., 3, 3)``."""
    a = _as_quat(q)
    v, w = a[..., :3], a[..., 3]
    eye = np.broadcast_to(np.eye(3), a.shape[:-1] + (3, 3))
    return (
        (2.0 * w**2 - 1.0)[..., None, None] * eye
        + 2.0 * v[..., :, None] * v[..., None, :]
        - 2.0 * w[..., None, None] * skew(v)
    )


def E_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """``E(Q) = q0 I + S(q)`` (3×3), so that ``q̇ = ½ E(Q) ω``."""
    a = _as_quat(q)
    return a[..., 3, None, None] * np.eye(3) + skew(a[..., :3])


def T_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """``T(Q) = [q0 I + S(q); −qᵀ]`` (4×3) of eq. (2): ``Q̇ = ½ T(Q) ω`` with body rates."""
    a = _as_quat(q)
    return np.concatenate([E_matrix(a), -a[..., None, :3]], axis=-2)


def rotate(q: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
    """``R(Q) v``: an inertial-frame vector expressed in the body frame of ``Q``."""
    return _binary(rot_rows, _as_quat(q), _as_vec(v), 3)


def error(q_d: ArrayLike, q: ArrayLike) -> NDArray[np.float64]:
    """Attitude error ``Q̃ = Q_d* ⊙ Q`` (erratum E9, corrected eq. 4).

    The body attitude relative to the desired frame; the paper's literal ``Q⁻¹ ⊙ Q_d``
    makes every follower unwind.
    """
    return _binary(conjmul_rows, _as_quat(q_d, "q_d"), _as_quat(q, "q"), 4)


def error_angle(q_d: ArrayLike, q: ArrayLike) -> NDArray[np.float64]:
    """Angle (rad, in [0, π]) of the rotation taking ``Q_d`` to ``Q``."""
    e = error(q_d, q)
    out = np.empty(e.shape[:-1])
    angle_rows(e.reshape(-1, 4), out.reshape(-1))
    return out


def exp_rotvec(rotvec: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion of a rotation vector (axis·angle, rad)."""
    a = _as_vec(rotvec, "rotvec")
    th = np.linalg.norm(a, axis=-1, keepdims=True)
    # sin(θ/2)/θ with its limit 1/2 at θ = 0
    k = np.where(th > 1e-12, np.sin(0.5 * th) / np.where(th > 1e-12, th, 1.0), 0.5)
    return np.concatenate([k * a, np.cos(0.5 * th)], axis=-1)


def to_rotation_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """Body → inertial direction cosine matrix ``R(Q)ᵀ`` (SciPy's ``as_matrix``)."""
    return np.swapaxes(rotation_matrix(q), -1, -2)


def from_rotation_matrix(m: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`to_rotation_matrix` (Shepperd's method), result with ``q0 ≥ 0``."""
    a = np.asarray(m, dtype=np.float64)
    if a.shape[-2:] != (3, 3):
        raise ValueError(f"from_rotation_matrix: expected shape (..., 3, 3), got {a.shape}")
    lead = a.shape[:-2]
    a2 = a.reshape(-1, 3, 3)
    out = np.empty((a2.shape[0], 4))
    tr = np.trace(a2, axis1=1, axis2=2)
    diag = np.diagonal(a2, axis1=1, axis2=2)
    choice = np.argmax(np.concatenate([diag, tr[:, None]], axis=1), axis=1)
    for k in range(a2.shape[0]):
        r = a2[k]
        c = choice[k]
        if c == 3:
            w = 0.5 * np.sqrt(1.0 + tr[k])
            out[k] = [(r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w),
                      (r[1, 0] - r[0, 1]) / (4 * w), w]
        else:
            i, j, l = c, (c + 1) % 3, (c + 2) % 3
            qi = 0.5 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[l, l])
            q = np.empty(4)
            q[i] = qi
            q[j] = (r[j, i] + r[i, j]) / (4 * qi)
            q[l] = (r[l, i] + r[i, l]) / (4 * qi)
            q[3] = (r[l, j] - r[j, l]) / (4 * qi)
            out[k] = q
    return hemisphere(out).reshape(lead + (4,))


def _axis_quat(axis: int, angle: NDArray) -> NDArray[np.float64]:
    out = np.zeros(angle.shape + (4,))
    out[..., axis] = np.sin(0.5 * angle)
    out[..., 3] = np.cos(0.5 * angle)
    return out


def from_euler_zyx(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> NDArray[np.float64]:
    """``Q = Q_z(yaw) ⊙ Q_y(pitch) ⊙ Q_x(roll)`` (rad), flipped so ``q0 ≥ 0`` (docs/spec.md §B.9)."""
    r, p, y = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (roll, pitch, yaw)))
    q = multiply(multiply(_axis_quat(2, y), _axis_quat(1, p)), _axis_quat(0, r))
    return hemisphere(q)


def to_euler_zyx(q: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`from_euler_zyx`: ``(..., 3)`` array of (roll, pitch, yaw) in rad."""
    a = _as_quat(q)
    x, y, z, w = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)
