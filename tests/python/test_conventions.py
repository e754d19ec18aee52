"""docs/conventions.md against scipy's Rotation, on the compiled core.

Ours: Hamilton, scalar first [w, x, y, z], q rotates body -> navigation
(active: R(q) v_body = v_nav), ZYX Euler returned as [roll, pitch, yaw].
scipy: scalar LAST [x, y, z, w], Rotation.apply is the same active rotation,
as_euler("ZYX") returns [yaw, pitch, roll].
"""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from strapdown import _core32, _core64

CORES = {"float64": (_core64, np.float64, 1e-12), "float32": (_core32, np.float32, 2e-6)}

# Non-degenerate quaternion components (normalised below).
quat_arrays = arrays(np.float64, (4,), elements=st.floats(-1, 1, allow_nan=False)).filter(
    lambda q: np.linalg.norm(q) > 0.1
)
vec3 = arrays(np.float64, (3,), elements=st.floats(-10, 10, allow_nan=False))


def wxyz_to_xyzw(q):
    return np.roll(q, -1, axis=-1)


def xyzw_to_wxyz(q):
    return np.roll(q, 1, axis=-1)


def unit(q):
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def same_attitude(a, b, tol):
    """q and -q are one attitude."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    d = np.minimum(np.abs(a - b).max(axis=-1), np.abs(a + b).max(axis=-1))
    return bool(np.all(d <= tol))


def c_in(core, x):
    c, dt, _ = CORES[core]
    return np.ascontiguousarray(np.atleast_2d(x), dtype=dt)


@pytest.mark.parametrize("core", CORES)
@settings(max_examples=200, deadline=None)
@given(q=quat_arrays, v=vec3)
def test_quat_to_dcm_is_scipy_active_body_to_nav(core, q, v):
    c, _, tol = CORES[core]
    q = unit(q)
    R = c.quat_to_dcm(c_in(core, q)).reshape(3, 3)
    ref = Rotation.from_quat(wxyz_to_xyzw(q))
    np.testing.assert_allclose(R, ref.as_matrix(), atol=tol * 4)
    # v_nav = R v_body = scipy apply
    np.testing.assert_allclose(R @ v, ref.apply(v), atol=tol * 40)


@pytest.mark.parametrize("core", CORES)
@settings(max_examples=200, deadline=None)
@given(q=quat_arrays)
def test_dcm_to_quat_matches_scipy(core, q):
    c, _, tol = CORES[core]
    ref = Rotation.from_quat(wxyz_to_xyzw(unit(q)))
    out = c.dcm_to_quat(c_in(core, ref.as_matrix().reshape(1, 9)))[0]
    assert out[0] >= 0  # documented: w >= 0
    assert same_attitude(out, xyzw_to_wxyz(ref.as_quat()), tol * 10)


@pytest.mark.parametrize("core", CORES)
@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("delta", [0.0, 1e-12, 1e-8, 1e-5, 1e-3])
def test_dcm_to_quat_near_180_deg(core, axis, delta):
    """The paper's eq. 2 divides by q4 = cos(angle/2): it fails here, ours must not."""
    c, _, tol = CORES[core]
    for sign in (1, -1):
        rv = np.zeros(3)
        rv[axis] = sign * (np.pi - delta)
        rv += 1e-3 * np.arange(1, 4) * (delta > 0)  # off-axis too
        ref = Rotation.from_rotvec(rv)
        out = c.dcm_to_quat(c_in(core, ref.as_matrix().reshape(1, 9)))[0]
        assert np.all(np.isfinite(out))
        assert same_attitude(out, xyzw_to_wxyz(ref.as_quat()), tol * 10)


@pytest.mark.parametrize("core", CORES)
@settings(max_examples=200, deadline=None)
@given(a=quat_arrays, b=quat_arrays)
def test_quat_mul_is_scipy_composition(core, a, b):
    """a (x) b applies b first, then a: scipy's Ra * Rb."""
    c, _, tol = CORES[core]
    a, b = unit(a), unit(b)
    out = c.quat_mul(c_in(core, a), c_in(core, b))[0]
    ref = Rotation.from_quat(wxyz_to_xyzw(a)) * Rotation.from_quat(wxyz_to_xyzw(b))
    assert same_attitude(out, xyzw_to_wxyz(ref.as_quat()), tol * 10)


def test_hamilton_not_jpl():
    """i j = k (Hamilton); JPL would give i j = -k."""
    i = np.array([[0.0, 1, 0, 0]])
    j = np.array([[0.0, 0, 1, 0]])
    np.testing.assert_array_equal(_core64.quat_mul(i, j), [[0, 0, 0, 1]])


@pytest.mark.parametrize("core", CORES)
@settings(max_examples=300, deadline=None)
@given(
    roll=st.floats(-3.1, 3.1),
    pitch=st.floats(-1.55, 1.55),  # 88.8 deg: away from gimbal lock
    yaw=st.floats(-3.1, 3.1),
)
def test_euler_zyx_matches_scipy(core, roll, pitch, yaw):
    c, _, tol = CORES[core]
    ref = Rotation.from_euler("ZYX", [yaw, pitch, roll])
    q = c.euler_to_quat(c_in(core, [roll, pitch, yaw]))[0]
    assert same_attitude(q, xyzw_to_wxyz(ref.as_quat()), tol * 10)
    # our [roll, pitch, yaw] is scipy's as_euler("ZYX") reversed
    e = c.quat_to_euler(c_in(core, xyzw_to_wxyz(ref.as_quat())))[0]
    # 1/cos(pitch) ~ 48 amplifies round-off at the edge of the range
    np.testing.assert_allclose(e, ref.as_euler("ZYX")[::-1], atol=tol * 500)


@pytest.mark.parametrize("core", CORES)
@pytest.mark.parametrize("pitch_sign", [1, -1])
def test_euler_at_gimbal_lock_is_finite_and_describes_q(core, pitch_sign):
    c, _, tol = CORES[core]
    rng = np.random.default_rng(3)
    for roll, yaw in rng.uniform(-3, 3, size=(50, 2)):
        ref = Rotation.from_euler("ZYX", [yaw, pitch_sign * np.pi / 2, roll])
        q = xyzw_to_wxyz(ref.as_quat())
        e = c.quat_to_euler(c_in(core, q))[0]
        assert np.all(np.isfinite(e))
        assert abs(e[1] - pitch_sign * np.pi / 2) < (1e-6 if core == "float64" else 2e-3)
        back = Rotation.from_euler("ZYX", e[::-1].astype(np.float64))
        assert (back.inv() * ref).magnitude() < (1e-6 if core == "float64" else 2e-3)


def test_ned_yaw_90_points_body_x_east():
    """NED: yaw +90 deg turns the nose (body x) from north to east; a
    level sensor at rest reads specific force [0, 0, -g] (it points up)."""
    q = _core64.euler_to_quat(np.array([[0.0, 0.0, np.pi / 2]]))
    R = _core64.quat_to_dcm(q).reshape(3, 3)
    np.testing.assert_allclose(R @ [1.0, 0, 0], [0, 1, 0], atol=1e-15)
    # pitch up +30 deg: the nose rises, i.e. gains a negative down component
    q = _core64.euler_to_quat(np.array([[0.0, np.radians(30), 0.0]]))
    R = _core64.quat_to_dcm(q).reshape(3, 3)
    np.testing.assert_allclose(R @ [1.0, 0, 0], [np.cos(np.radians(30)), 0, -0.5], atol=1e-15)
    # roll right +30 deg: the right wing (body y) goes down
    q = _core64.euler_to_quat(np.array([[np.radians(30), 0.0, 0.0]]))
    R = _core64.quat_to_dcm(q).reshape(3, 3)
    np.testing.assert_allclose(R @ [0, 1.0, 0], [0, np.cos(np.radians(30)), 0.5], atol=1e-15)


@pytest.mark.parametrize("core", CORES)
@settings(max_examples=100, deadline=None)
@given(q=quat_arrays, w=vec3, dt=st.floats(1e-4, 0.5))
def test_kin_step_is_body_rate_on_the_right(core, q, w, dt):
    """Body rates compose on the right: q+ = q (x) exp(w dt / 2) = R_q * R(w dt)."""
    c, _, tol = CORES[core]
    q = unit(q)
    out = c.kin_step(c_in(core, q), c_in(core, w), np.ascontiguousarray([dt], dtype=CORES[core][1]))[0]
    ref = Rotation.from_quat(wxyz_to_xyzw(q)) * Rotation.from_rotvec(w * dt)
    assert same_attitude(out, xyzw_to_wxyz(ref.as_quat()), tol * 50)


def test_float32_agrees_with_float64_conversions():
    rng = np.random.default_rng(7)
    R = Rotation.random(2000, random_state=rng)
    q = xyzw_to_wxyz(R.as_quat())
    q32 = q.astype(np.float32)
    np.testing.assert_allclose(_core32.quat_to_dcm(q32), _core64.quat_to_dcm(q), atol=1e-6)
    dcm = R.as_matrix().reshape(-1, 9)
    np.testing.assert_allclose(_core32.dcm_to_quat(dcm.astype(np.float32)), _core64.dcm_to_quat(dcm),
                               atol=2e-6)
    e64 = _core64.quat_to_euler(q)
    e32 = _core32.quat_to_euler(q32)
    keep = np.abs(e64[:, 1]) < np.radians(85)  # away from the singularity
    np.testing.assert_allclose(e32[keep], e64[keep], atol=1e-5)
    p = np.ascontiguousarray(q[::-1])
    np.testing.assert_allclose(_core32.quat_mul(q32, p.astype(np.float32)), _core64.quat_mul(q, p),
                               atol=1e-6)


def test_quat_module_against_scipy():
    """strapdown.quat (the package's one set of quaternion helpers) against scipy's
    Rotation: product, inverse, log/exp, angle, Euler ZYX and DCM, body -> navigation."""
    from scipy.spatial.transform import Rotation

    from strapdown import quat
    rng = np.random.default_rng(5)
    ra, rb = Rotation.random(50, random_state=rng), Rotation.random(50, random_state=rng)
    a, b = xyzw_to_wxyz(ra.as_quat()), xyzw_to_wxyz(rb.as_quat())
    ab = Rotation.from_quat(quat.mul(a, b)[:, [1, 2, 3, 0]])
    np.testing.assert_allclose((ab.inv() * (ra * rb)).magnitude(), 0, atol=1e-12)
    np.testing.assert_allclose(quat.angle(a, b), (ra.inv() * rb).magnitude(), atol=1e-12)
    np.testing.assert_allclose(2 * quat.log(a), ra.as_rotvec(), atol=1e-12)  # the shortest way
    np.testing.assert_allclose(quat.angle(quat.exp(quat.log(a)), a), 0, atol=1e-12)
    np.testing.assert_allclose(quat.angle(quat.mul(a, quat.conj(a)), [[1.0, 0, 0, 0]] * 50), 0,
                               atol=1e-12)
    np.testing.assert_allclose(quat.to_dcm(a), ra.as_matrix(), atol=1e-12)
    e = quat.euler_deg(a)  # roll, pitch, yaw = scipy's intrinsic ZYX reversed
    np.testing.assert_allclose(e[:, ::-1], ra.as_euler("ZYX", degrees=True), atol=1e-9)
    np.testing.assert_allclose(quat.angle(quat.from_euler(np.radians(e)), a), 0, atol=1e-9)
    flipped = a * np.where(np.arange(50) % 2, -1.0, 1.0)[:, None]
    s = quat.sign_continuous(np.repeat(flipped[:1], 3, axis=0) * [[1], [-1], [1]])
    assert (np.einsum("ij,ij->i", s[1:], s[:-1]) > 0).all()
