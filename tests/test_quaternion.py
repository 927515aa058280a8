"""Numerical oracles for ``uav_attitude_env.quaternion`` against SciPy's ``Rotation``.

SciPy uses the same scalar-last order and the Hamilton product, so ``multiply(p, q)`` must be
the quaternion of ``Rotation(p) * Rotation(q)`` (up to the double cover sign), and SciPy's
``as_matrix()`` is body → inertial, i.e. the transpose of the paper's ``R(Q)``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from uav_attitude_env import quaternion as quat

RNG_SEED = 1234
N = 200


@pytest.fixture(scope="module")
def rng():
    return np.random.default_rng(RNG_SEED)


def _rand_quats(rng, n=N):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _same_rotation(a, b, atol=1e-12):
    """True where quaternions a and b are equal up to the sign of the double cover."""
    a, b = np.asarray(a), np.asarray(b)
    s = np.sign(np.sum(a * b, axis=-1, keepdims=True))
    s[s == 0] = 1.0
    np.testing.assert_allclose(a, s * b, atol=atol, rtol=0)


def test_product_is_scipy_composition(rng):
    p, q = _rand_quats(rng), _rand_quats(rng)
    ours = quat.multiply(p, q)
    ref = (Rotation.from_quat(p) * Rotation.from_quat(q)).as_quat()
    _same_rotation(ours, ref)
    # The product of two unit quaternions is exact, not just up to sign: check it
    # against the component formula of eq. (3) written out independently.
    pv, p0 = p[:, :3], p[:, 3:]
    qv, q0 = q[:, :3], q[:, 3:]
    eq3 = np.concatenate([p0 * qv + q0 * pv + np.cross(pv, qv),
                          p0 * q0 - np.sum(pv * qv, -1, keepdims=True)], -1)
    np.testing.assert_allclose(ours, eq3, atol=1e-14)


def test_product_of_unnormalised_is_bilinear(rng):
    p, q = rng.normal(size=(10, 4)), rng.normal(size=(10, 4))
    np.testing.assert_allclose(quat.multiply(2.0 * p, 3.0 * q), 6.0 * quat.multiply(p, q),
                               atol=1e-12)


def test_rotation_matrix_is_scipy_transpose(rng):
    q = _rand_quats(rng)
    R = quat.rotation_matrix(q)
    ref = Rotation.from_quat(q).as_matrix()
    np.testing.assert_allclose(R, np.swapaxes(ref, -1, -2), atol=1e-13)
    np.testing.assert_allclose(quat.to_rotation_matrix(q), ref, atol=1e-13)
    # orthonormal, det +1
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-13)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_rotate_is_inertial_to_body(rng):
    q = _rand_quats(rng)
    v = rng.normal(size=(N, 3))
    ours = quat.rotate(q, v)
    ref = Rotation.from_quat(q).inv().apply(v)
    np.testing.assert_allclose(ours, ref, atol=1e-13)
    np.testing.assert_allclose(ours, np.einsum("nij,nj->ni", quat.rotation_matrix(q), v),
                               atol=1e-13)


def test_conjugate_is_inverse(rng):
    q = _rand_quats(rng)
    c = quat.conjugate(q)
    _same_rotation(c, Rotation.from_quat(q).inv().as_quat())
    ident = np.broadcast_to(quat.IDENTITY, q.shape)
    np.testing.assert_allclose(quat.multiply(q, c), ident, atol=1e-14)
    np.testing.assert_allclose(quat.multiply(c, q), ident, atol=1e-14)
    # the input is not modified
    q2 = q.copy()
    quat.conjugate(q2)
    np.testing.assert_array_equal(q2, q)


def test_from_rotation_matrix_round_trip_and_scipy(rng):
    q = _rand_quats(rng)
    # include the branches of Shepperd's method: near 180° about each axis, identity
    special = np.array([[1, 0, 0, 1e-3], [0, 1, 0, 1e-3], [0, 0, 1, 1e-3], [0, 0, 0, 1.0],
                        [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]], float)
    q = np.concatenate([q, special / np.linalg.norm(special, axis=-1, keepdims=True)])
    m = Rotation.from_quat(q).as_matrix()
    back = quat.from_rotation_matrix(m)
    assert np.all(back[:, 3] >= 0)
    _same_rotation(back, q, atol=1e-12)
    _same_rotation(back, Rotation.from_matrix(m).as_quat(), atol=1e-12)
    # batched leading dims
    back2 = quat.from_rotation_matrix(m[:12].reshape(3, 4, 3, 3))
    assert back2.shape == (3, 4, 4)
    np.testing.assert_allclose(back2.reshape(12, 4), back[:12], atol=1e-15)


def test_euler_zyx_against_scipy_and_round_trip(rng):
    n = N
    roll = rng.uniform(-np.pi, np.pi, n)
    pitch = rng.uniform(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3, n)
    yaw = rng.uniform(-np.pi, np.pi, n)
    q = quat.from_euler_zyx(roll, pitch, yaw)
    assert q.shape == (n, 4)
    assert np.all(q[:, 3] >= 0)
    # intrinsic Z-Y-X with (yaw, pitch, roll): Q = Qz(yaw) ⊙ Qy(pitch) ⊙ Qx(roll)
    ref = Rotation.from_euler("ZYX", np.stack([yaw, pitch, roll], -1))
    _same_rotation(q, ref.as_quat(), atol=1e-13)
    ang = quat.to_euler_zyx(q)
    np.testing.assert_allclose(ang, np.stack([roll, pitch, yaw], -1), atol=1e-9)
    np.testing.assert_allclose(ang, ref.as_euler("ZYX")[:, ::-1], atol=1e-9)
    # scalars broadcast
    q1 = quat.from_euler_zyx(0.1, 0.2, 0.3)
    assert q1.shape == (4,)
    _same_rotation(q1, Rotation.from_euler("ZYX", [0.3, 0.2, 0.1]).as_quat())


def test_exp_rotvec_is_scipy_from_rotvec(rng):
    rv = rng.normal(size=(N, 3)) * rng.uniform(0, np.pi, (N, 1))
    rv = np.concatenate([rv, np.zeros((1, 3)), [[1e-14, 0, 0]]])
    ours = quat.exp_rotvec(rv)
    np.testing.assert_allclose(ours, Rotation.from_rotvec(rv).as_quat(canonical=False), atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(ours, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_array_equal(quat.exp_rotvec(np.zeros(3)), quat.IDENTITY)


def test_error_and_error_angle(rng):
    qd, q = _rand_quats(rng), _rand_quats(rng)
    e = quat.error(qd, q)
    np.testing.assert_allclose(e, quat.multiply(quat.conjugate(qd), q), atol=1e-15)
    ref = Rotation.from_quat(qd).inv() * Rotation.from_quat(q)
    _same_rotation(e, ref.as_quat())
    ang = quat.error_angle(qd, q)
    np.testing.assert_allclose(ang, ref.magnitude(), atol=1e-10)
    assert np.all((ang >= 0) & (ang <= np.pi))
    # invariant to the sign of either quaternion (same physical attitude)
    np.testing.assert_allclose(quat.error_angle(-qd, q), ang, atol=1e-12)
    np.testing.assert_allclose(quat.error_angle(qd, -q), ang, atol=1e-12)
    np.testing.assert_allclose(quat.error_angle(q, q), 0.0, atol=1e-7)


def test_T_and_E_identities(rng):
    q = _rand_quats(rng)
    w = rng.normal(size=(N, 3))
    T = quat.T_matrix(q)
    E = quat.E_matrix(q)
    assert T.shape == (N, 4, 3) and E.shape == (N, 3, 3)
    qdot = 0.5 * np.einsum("nij,nj->ni", T, w)
    w0 = np.concatenate([w, np.zeros((N, 1))], -1)
    np.testing.assert_allclose(qdot, 0.5 * quat.multiply(q, w0), atol=1e-14)
    np.testing.assert_allclose(T[:, :3], E, atol=0)
    np.testing.assert_allclose(T[:, 3], -q[:, :3], atol=0)
    # T(Q)ᵀ T(Q) = I and T(Q)ᵀ Q = 0 for unit Q (Q̇ stays tangent to S³)
    TtT = np.swapaxes(T, -1, -2) @ T
    np.testing.assert_allclose(TtT, np.broadcast_to(np.eye(3), TtT.shape), atol=1e-14)
    np.testing.assert_allclose(np.einsum("nij,ni->nj", T, q), 0.0, atol=1e-14)
    # derivative check: R(Q(t)) along Q̇ = ½T(Q)ω satisfies Ṙ = −S(ω)R (body rates)
    h = 1e-6
    qp = quat.normalize(q + h * qdot)
    qm = quat.normalize(q - h * qdot)
    Rdot = (quat.rotation_matrix(qp) - quat.rotation_matrix(qm)) / (2 * h)
    np.testing.assert_allclose(Rdot, -quat.skew(w) @ quat.rotation_matrix(q), atol=1e-8)


def test_skew_normalize_hemisphere(rng):
    a, b = rng.normal(size=(N, 3)), rng.normal(size=(N, 3))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", quat.skew(a), b), np.cross(a, b),
                               atol=1e-14)
    q = rng.normal(size=(N, 4)) * 3
    n = quat.normalize(q)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(n * np.linalg.norm(q, axis=-1, keepdims=True), q, atol=1e-13)
    hq = quat.hemisphere(n)
    assert np.all(hq[:, 3] >= 0)
    _same_rotation(hq, n, atol=0)


def test_broadcasting_over_leading_dims(rng):
    p = _rand_quats(rng, 5).reshape(5, 1, 4)
    q = _rand_quats(rng, 3).reshape(1, 3, 4)
    v = rng.normal(size=(2, 1, 1, 3))
    out = quat.multiply(p, q)
    assert out.shape == (5, 3, 4)
    err = quat.error(p, q)
    rot = quat.rotate(q, v)
    assert rot.shape == (2, 1, 3, 3)
    ang = quat.error_angle(p, q)
    assert ang.shape == (5, 3)
    for i in range(5):
        for j in range(3):
            np.testing.assert_allclose(out[i, j], quat.multiply(p[i, 0], q[0, j]), atol=1e-15)
            np.testing.assert_allclose(err[i, j], quat.error(p[i, 0], q[0, j]), atol=1e-15)
            assert ang[i, j] == pytest.approx(quat.error_angle(p[i, 0], q[0, j]), abs=1e-15)
    for k in range(2):
        for j in range(3):
            np.testing.assert_allclose(rot[k, 0, j], quat.rotate(q[0, j], v[k, 0, 0]), atol=1e-15)
    # a single quaternion against a batch
    one = quat.multiply(quat.IDENTITY, q)
    np.testing.assert_allclose(one, q, atol=0)
    assert quat.rotation_matrix(q).shape == (1, 3, 3, 3)
    assert quat.T_matrix(p).shape == (5, 1, 4, 3)
    assert quat.exp_rotvec(v).shape == (2, 1, 1, 4)
    assert quat.to_euler_zyx(p).shape == (5, 1, 3)


@pytest.mark.parametrize(
    "call",
    [
        lambda: quat.multiply(np.zeros(3), quat.IDENTITY),
        lambda: quat.multiply(quat.IDENTITY, np.zeros((2, 5))),
        lambda: quat.conjugate(np.zeros(3)),
        lambda: quat.conjugate(1.0),
        lambda: quat.rotate(quat.IDENTITY, np.zeros(4)),
        lambda: quat.rotate(np.zeros(3), np.zeros(3)),
        lambda: quat.error(np.zeros(3), quat.IDENTITY),
        lambda: quat.error_angle(quat.IDENTITY, np.zeros(5)),
        lambda: quat.rotation_matrix(np.zeros((2, 3))),
        lambda: quat.T_matrix(np.zeros(3)),
        lambda: quat.E_matrix(np.zeros(5)),
        lambda: quat.from_rotation_matrix(np.eye(4)),
        lambda: quat.from_rotation_matrix(np.zeros((3, 4))),
        lambda: quat.exp_rotvec(np.zeros(4)),
        lambda: quat.skew(np.zeros(2)),
        lambda: quat.to_euler_zyx(np.zeros(3)),
        lambda: quat.normalize(np.zeros(4)),
        lambda: quat.normalize([np.nan, 0, 0, 1]),
        lambda: quat.multiply(np.zeros((2, 4)), np.zeros((3, 4))),  # non-broadcastable
    ],
)
def test_bad_shapes_raise_value_error(call):
    with pytest.raises(ValueError):
        call()
