"""Property tests of stylegraft.quat against scipy's Rotation (an independent implementation)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.spatial.transform import Rotation

from stylegraft import quat

ORDERS = ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]
SHAPES = st.sampled_from([(), (3,), (2, 5)])
PROPS = settings(max_examples=30, deadline=None)
PER_ORDER = settings(max_examples=15, deadline=None)  # x 6 orders
ATOL = 1e-10

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
angle = st.floats(-np.pi, np.pi, allow_nan=False, allow_infinity=False)


@st.composite
def quats(draw, shape=None):
    """Unit quaternions [*shape, 4] (arbitrary sign, so both hemispheres occur)."""
    shape = draw(SHAPES) if shape is None else shape
    q = draw(hnp.arrays(np.float64, (*shape, 4), elements=finite))
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    assume(np.all(n > 1e-3))
    return q / n


@st.composite
def vectors(draw, shape, lo=1e-3, scale=10.0):
    """Vectors [*shape, 3] with norm >= lo."""
    v = draw(hnp.arrays(np.float64, (*shape, 3), elements=finite)) * scale
    assume(np.all(np.linalg.norm(v, axis=-1) >= lo))
    return v


def scipy_rot(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(quat.to_xyzw(q).reshape(-1, 4))


def from_scipy(r: Rotation, shape: tuple[int, ...]) -> np.ndarray:
    return quat.from_xyzw(r.as_quat()).reshape(*shape, 4)


def assert_same_rotation(a: np.ndarray, b: np.ndarray, atol: float = ATOL) -> None:
    """a and b are the same rotations: equal up to the sign of each quaternion."""
    a, b = np.broadcast_arrays(a, b)
    sign = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    np.testing.assert_allclose(a, sign * b, rtol=0, atol=atol)


def rotation_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (radians, in [0, pi]) of the rotation taking a to b; accurate for small angles."""
    d = quat.mul(quat.inv(a), b)
    return 2.0 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0]))


def wrap(x: np.ndarray) -> np.ndarray:
    return (x + np.pi) % (2 * np.pi) - np.pi


# -- Euler angles ------------------------------------------------------------------------------
@pytest.mark.parametrize("order", ORDERS)
@PER_ORDER
@given(shape=SHAPES, data=st.data())
def test_from_euler_matches_scipy_intrinsic(order, shape, data):
    """from_euler(a, order) is scipy's intrinsic (uppercase) rotation R = R_a0 R_a1 R_a2."""
    a = data.draw(hnp.arrays(np.float64, (*shape, 3), elements=angle))
    expected = from_scipy(Rotation.from_euler(order, a.reshape(-1, 3)), shape)
    got = quat.from_euler(a, order)
    assert got.shape == (*shape, 4)
    assert_same_rotation(got, expected)


def test_from_euler_composes_left_to_right_by_hand():
    """ZXY with (90, 90, 0) degrees: x -> Rz(Rx(x)) = y, z -> Rz(Rx(z)) = Rz(-y) = x."""
    q = quat.from_euler(np.radians([90.0, 90.0, 0.0]), "ZXY")
    np.testing.assert_allclose(quat.rotate(q, np.array([1.0, 0, 0])), [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(quat.rotate(q, np.array([0, 0, 1.0])), [1, 0, 0], atol=1e-15)


@pytest.mark.parametrize("order", ORDERS)
@PER_ORDER
@given(q=quats())
def test_to_euler_reproduces_the_rotation(order, q):
    """from_euler(to_euler(q)) is q up to sign, with the middle angle in [-pi/2, pi/2]."""
    e = quat.to_euler(q, order)
    assert e.shape == q.shape[:-1] + (3,)
    assert np.all(np.abs(e[..., 1]) <= np.pi / 2 + 1e-12)
    assert np.all(np.abs(e) <= np.pi + 1e-12)
    back = quat.from_euler(e, order)
    back = np.where(np.sum(back * q, axis=-1, keepdims=True) < 0, -back, back)
    # Near gimbal lock the first and last angles come from entries of size cos(mid): the error
    # grows like 1e-16 / cos(mid), capped where the lock branch takes over (cos(mid) < 1e-8).
    tol = np.minimum(1e-7, 1e-12 + 1e-15 / np.cos(e[..., 1]))
    assert np.all(np.abs(back - q).max(axis=-1) <= tol)


@pytest.mark.parametrize("order", ORDERS)
@PER_ORDER
@given(shape=SHAPES, data=st.data())
def test_to_euler_matches_scipy_away_from_gimbal_lock(order, shape, data):
    """Away from gimbal lock Euler angles are unique and equal scipy's as_euler."""
    a = data.draw(hnp.arrays(np.float64, (*shape, 3), elements=angle))
    a[..., 1] = np.clip(a[..., 1], -1.5, 1.5)  # |mid| <= 86 degrees
    q = quat.from_euler(a, order)
    expected = scipy_rot(q).as_euler(order).reshape(*shape, 3)
    np.testing.assert_allclose(wrap(quat.to_euler(q, order) - expected), 0.0, atol=1e-9)
    np.testing.assert_allclose(wrap(quat.to_euler(q, order) - a), 0.0, atol=1e-9)


NEAR_LOCK = st.sampled_from(
    [0.0, 1e-15, -1e-13, 1e-11, -1e-9, 3e-9, -1e-8, 3e-8, -1e-7, 1e-6, -1e-5]
)


@pytest.mark.parametrize("order", ORDERS)
@PER_ORDER
@given(first=angle, last=angle, side=st.sampled_from([1.0, -1.0]), eps=NEAR_LOCK)
def test_to_euler_near_gimbal_lock(order, first, last, side, eps):
    """With the middle angle at or within 1e-5 of +-90 degrees the rotation is still reproduced."""
    a = np.array([first, side * (np.pi / 2 - eps), last])
    q = quat.from_euler(a, order)
    e = quat.to_euler(q, order)
    assert_same_rotation(quat.from_euler(e, order), q, atol=1e-7)
    # past 90 degrees the same rotation is spelled with the middle angle mirrored back
    assert abs(abs(e[1]) - (np.pi / 2 - abs(eps))) < 1e-7


@pytest.mark.parametrize("order", ORDERS)
def test_to_euler_exact_gimbal_lock_puts_everything_in_first_angle(order):
    """At exactly +-90 degrees the last angle is zero and the first carries the rotation."""
    a = np.array([[0.3, np.pi / 2, -0.4], [-1.2, -np.pi / 2, 0.5], [2.0, np.pi / 2, 2.5]])
    q = quat.from_euler(a, order)
    e = quat.to_euler(q, order)
    np.testing.assert_array_equal(e[:, 2], 0.0)
    np.testing.assert_allclose(e[:, 1], a[:, 1], atol=1e-12)
    assert_same_rotation(quat.from_euler(e, order), q, atol=1e-12)


@pytest.mark.parametrize("order", ["XXY", "XYX", "ZZZ"])
def test_to_euler_rejects_repeated_axes(order):
    """Only Tait-Bryan orders (three different axes) are supported."""
    with pytest.raises(ValueError, match="three different axes"):
        quat.to_euler(quat.identity(), order)


# -- products, inverse, rotation of vectors ------------------------------------------------------
@PROPS
@given(shape=SHAPES, data=st.data())
def test_mul_matches_scipy_composition(shape, data):
    """mul(a, b) is scipy's a * b (apply b first)."""
    a, b = data.draw(quats(shape)), data.draw(quats(shape))
    expected = from_scipy(scipy_rot(a) * scipy_rot(b), shape)
    assert_same_rotation(quat.mul(a, b), expected)


@PROPS
@given(shape=SHAPES, data=st.data())
def test_mul_is_associative_and_broadcasts(shape, data):
    """(a b) c = a (b c), and a single quaternion broadcasts against a batch."""
    a, b, c = data.draw(quats(())), data.draw(quats(shape)), data.draw(quats(shape))
    np.testing.assert_allclose(quat.mul(quat.mul(a, b), c), quat.mul(a, quat.mul(b, c)), atol=1e-12)
    assert quat.mul(a, b).shape == (*shape, 4)


@PROPS
@given(shape=SHAPES, data=st.data())
def test_rotate_matches_scipy_apply(shape, data):
    """rotate(q, v) is scipy's apply, and agrees with the matrix product to_matrix(q) @ v."""
    q, v = data.draw(quats(shape)), data.draw(vectors(shape))
    expected = scipy_rot(q).apply(v.reshape(-1, 3)).reshape(*shape, 3)
    got = quat.rotate(q, v)
    np.testing.assert_allclose(got, expected, atol=1e-12)
    np.testing.assert_allclose(got, np.einsum("...ij,...j->...i", quat.to_matrix(q), v), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(got, axis=-1), np.linalg.norm(v, axis=-1), rtol=1e-12)


@PROPS
@given(shape=SHAPES, data=st.data())
def test_inv_undoes_the_rotation(shape, data):
    """inv(q) is scipy's inverse; q inv(q) is the identity; rotate(inv q, rotate(q, v)) = v."""
    q, v = data.draw(quats(shape)), data.draw(vectors(shape))
    assert_same_rotation(quat.inv(q), from_scipy(scipy_rot(q).inv(), shape))
    np.testing.assert_allclose(quat.mul(q, quat.inv(q)), quat.identity(shape), atol=1e-12)
    np.testing.assert_allclose(quat.mul(quat.inv(q), q), quat.identity(shape), atol=1e-12)
    np.testing.assert_allclose(quat.rotate(quat.inv(q), quat.rotate(q, v)), v, atol=1e-12)


def test_cross_matches_numpy():
    """quat.cross is the ordinary cross product, broadcasting like np.cross."""
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(4, 5, 3)), rng.normal(size=(5, 3))
    np.testing.assert_allclose(quat.cross(a, b), np.cross(a, b), atol=1e-14)


def test_identity_normalize_and_xyzw_reordering():
    """identity has the given shape; normalize gives unit norm; xyzw <-> wxyz are inverses."""
    q = quat.identity((2, 3))
    assert q.shape == (2, 3, 4) and np.all(q[..., 0] == 1) and np.all(q[..., 1:] == 0)
    raw = np.array([[2.0, 0, 0, 0], [1.0, 2.0, 3.0, 4.0]])
    np.testing.assert_allclose(np.linalg.norm(quat.normalize(raw), axis=-1), 1.0, rtol=1e-15)
    np.testing.assert_allclose(quat.normalize(raw)[1], raw[1] / np.sqrt(30.0))
    np.testing.assert_array_equal(quat.to_xyzw(raw[1]), [2.0, 3.0, 4.0, 1.0])
    np.testing.assert_array_equal(quat.from_xyzw(quat.to_xyzw(raw)), raw)


@PROPS
@given(shape=SHAPES, data=st.data())
def test_from_axis_angle_matches_scipy(shape, data):
    """from_axis_angle(n, t) is scipy's from_rotvec(t n) for a unit axis n."""
    n = data.draw(vectors(shape, lo=0.1))
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    t = data.draw(hnp.arrays(np.float64, shape, elements=st.floats(-6.0, 6.0)))
    expected = from_scipy(Rotation.from_rotvec((t[..., None] * n).reshape(-1, 3)), shape)
    assert_same_rotation(quat.from_axis_angle(n, t), expected)


# -- matrices ------------------------------------------------------------------------------------
@PROPS
@given(q=quats())
def test_to_matrix_matches_scipy_and_is_a_rotation(q):
    """to_matrix equals scipy's as_matrix and is orthonormal with determinant +1."""
    m = quat.to_matrix(q)
    assert m.shape == q.shape[:-1] + (3, 3)
    np.testing.assert_allclose(m, scipy_rot(q).as_matrix().reshape(m.shape), atol=1e-12)
    eye = np.broadcast_to(np.eye(3), m.shape)
    np.testing.assert_allclose(np.swapaxes(m, -1, -2) @ m, eye, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-12)


@PROPS
@given(q=quats())
def test_matrix_round_trip(q):
    """from_matrix(to_matrix(q)) is q up to sign, with w >= 0, and matches scipy's from_matrix."""
    back = quat.from_matrix(quat.to_matrix(q))
    assert np.all(back[..., 0] >= 0)
    assert_same_rotation(back, q, atol=1e-12)
    m = quat.to_matrix(q).reshape(-1, 3, 3)
    assert_same_rotation(back, from_scipy(Rotation.from_matrix(m), q.shape[:-1]), atol=1e-12)


@pytest.mark.parametrize(
    "axis", [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [1.0, 1.0, 0], [0, 1.0, -1.0]]
)
@pytest.mark.parametrize("angle_rad", [np.pi, np.pi - 1e-3, 0.0, 1e-9, 2.0])
def test_from_matrix_every_shepperd_branch(axis, angle_rad):
    """Half turns about each axis (the diagonal branches) and small turns (trace branch) round-trip."""
    n = np.asarray(axis) / np.linalg.norm(axis)
    q = quat.from_axis_angle(n, np.array(angle_rad))
    assert_same_rotation(quat.from_matrix(quat.to_matrix(q)), q, atol=1e-12)


# -- rotation vectors ----------------------------------------------------------------------------
@PROPS
@given(q=quats())
def test_rotvec_round_trip_from_quaternion(q):
    """from_rotvec(to_rotvec(q)) is q up to sign; to_rotvec is scipy's shortest-arc as_rotvec."""
    r = quat.to_rotvec(q)
    assert np.all(np.linalg.norm(r, axis=-1) <= np.pi + 1e-12)
    assert_same_rotation(quat.from_rotvec(r), q, atol=1e-12)
    expected = scipy_rot(q).as_rotvec().reshape(r.shape)
    # a half turn is pi * n or -pi * n: both are right
    half_turn = np.linalg.norm(r, axis=-1, keepdims=True) > np.pi - 1e-9
    expected = np.where(
        half_turn & (np.sum(r * expected, -1, keepdims=True) < 0), -expected, expected
    )
    np.testing.assert_allclose(r, expected, atol=1e-9)


@PROPS
@given(
    shape=SHAPES,
    data=st.data(),
    norm=st.one_of(
        st.floats(1e-300, 1e-6),  # tiny: the Taylor branches
        st.floats(1e-6, 3.0),
        st.floats(np.pi - 1e-4, np.pi - 1e-12),  # near a half turn
    ),
)
def test_rotvec_round_trip_from_rotvec(shape, data, norm):
    """to_rotvec(from_rotvec(r)) = r to relative precision for |r| from 1e-300 up to just below pi."""
    d = data.draw(vectors(shape, lo=0.1))
    r = norm * d / np.linalg.norm(d, axis=-1, keepdims=True)
    q = quat.from_rotvec(r)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, rtol=1e-14)
    np.testing.assert_allclose(quat.to_rotvec(q), r, rtol=1e-12, atol=norm * 1e-12)
    expected = from_scipy(Rotation.from_rotvec(r.reshape(-1, 3)), shape)
    assert_same_rotation(q, expected, atol=1e-12)


def test_rotvec_zero_and_half_turn():
    """The zero vector is the identity; a half turn comes back as +-pi times its axis."""
    np.testing.assert_array_equal(quat.from_rotvec(np.zeros(3)), [1.0, 0, 0, 0])
    np.testing.assert_array_equal(quat.to_rotvec(quat.identity()), [0.0, 0, 0])
    n = np.array([0.0, 0.6, 0.8])
    r = quat.to_rotvec(quat.from_rotvec(np.pi * n))
    assert np.allclose(r, np.pi * n, atol=1e-12) or np.allclose(r, -np.pi * n, atol=1e-12)


# -- between ---------------------------------------------------------------------------------------
@PROPS
@given(shape=SHAPES, data=st.data())
def test_between_maps_u_onto_v_by_the_shortest_arc(shape, data):
    """rotate(between(u, v), u/|u|) = v/|v|, turning by the angle between them about u x v."""
    u, v = data.draw(vectors(shape)), data.draw(vectors(shape))
    un = u / np.linalg.norm(u, axis=-1, keepdims=True)
    vn = v / np.linalg.norm(v, axis=-1, keepdims=True)
    q = quat.between(u, v)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, rtol=1e-14)
    np.testing.assert_allclose(quat.rotate(q, un), vn, atol=1e-7)
    expected = np.arccos(np.clip(np.sum(un * vn, axis=-1), -1, 1))
    np.testing.assert_allclose(rotation_angle(quat.identity(shape), q), expected, atol=1e-7)
    # the axis is orthogonal to both (shortest arc)
    np.testing.assert_allclose(np.sum(q[..., 1:] * un, axis=-1), 0.0, atol=1e-7)
    np.testing.assert_allclose(np.sum(q[..., 1:] * vn, axis=-1), 0.0, atol=1e-7)


@PROPS
@given(
    shape=SHAPES,
    data=st.data(),
    gap=st.sampled_from([0.0, 1e-14, 1e-12, 1e-10, 1e-9, 1e-8, 3e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-2]),
)
def test_between_opposite_and_nearly_opposite(shape, data, gap):
    """Opposite vectors (and ones up to 1e-2 from opposite) still map onto each other."""
    u = data.draw(vectors(shape, lo=0.1))
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    p = data.draw(vectors(shape, lo=0.1))
    p = p - np.sum(p * u, axis=-1, keepdims=True) * u
    assume(np.all(np.linalg.norm(p, axis=-1) > 1e-3))
    p = p / np.linalg.norm(p, axis=-1, keepdims=True)
    v = -u + gap * p
    vn = v / np.linalg.norm(v, axis=-1, keepdims=True)
    q = quat.between(u, 3.0 * v)
    assert np.all(np.isfinite(q))
    np.testing.assert_allclose(quat.rotate(q, u), vn, atol=1e-7)


@pytest.mark.parametrize(
    "u", [[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, 0, -2.0], [1.0, 1e-9, 0], [0.3, -0.4, 1.2]]
)
def test_between_exactly_opposite_is_a_half_turn(u):
    """between(u, -u) is a 180-degree turn about an axis orthogonal to u (also for u along x)."""
    u = np.asarray(u)
    q = quat.between(u, -u)
    un = u / np.linalg.norm(u)
    np.testing.assert_allclose(quat.rotate(q, un), -un, atol=1e-12)
    assert abs(q[0]) < 1e-12
    assert abs(np.dot(q[1:], un)) < 1e-12


def test_between_parallel_is_identity():
    """Parallel vectors (of any lengths) give the identity."""
    u = np.array([[0.2, -1.0, 3.0], [1.0, 0, 0]])
    assert_same_rotation(quat.between(u, 5 * u), quat.identity((2,)), atol=1e-15)


# -- slerp -----------------------------------------------------------------------------------------
@PROPS
@given(shape=SHAPES, data=st.data())
def test_slerp_endpoints(shape, data):
    """t = 0 gives a exactly; t = 1 gives b's rotation (b or -b)."""
    a, b = data.draw(quats(shape)), data.draw(quats(shape))
    np.testing.assert_allclose(quat.slerp(a, b, np.zeros(shape)), a, atol=1e-12)
    assert_same_rotation(quat.slerp(a, b, np.ones(shape)), b, atol=1e-12)


@PROPS
@given(a=quats(()), b=quats(()))
def test_slerp_constant_angular_speed_on_the_shortest_path(a, b):
    """angle(a, slerp(t)) = t * angle(a, b) with angle(a, b) <= pi, and the rest is (1 - t) * it."""
    t = np.linspace(0.0, 1.0, 11)
    total = rotation_angle(a, b)
    assert total <= np.pi + 1e-12
    path = quat.slerp(np.broadcast_to(a, (11, 4)), np.broadcast_to(b, (11, 4)), t)
    np.testing.assert_allclose(np.linalg.norm(path, axis=-1), 1.0, rtol=1e-13)
    np.testing.assert_allclose(rotation_angle(a, path), t * total, atol=1e-9)
    np.testing.assert_allclose(rotation_angle(path, b), (1 - t) * total, atol=1e-9)
    # equal steps between consecutive samples
    np.testing.assert_allclose(rotation_angle(path[:-1], path[1:]), total / 10, atol=1e-9)


def test_slerp_takes_the_short_way_round():
    """From identity to a 270-degree turn about z the path goes -90 degrees, not +270."""
    a = quat.identity()
    b = quat.from_axis_angle(np.array([0.0, 0, 1]), np.radians(270.0))  # w < 0 hemisphere
    mid = quat.slerp(a, b, np.array(0.5))
    assert_same_rotation(mid, quat.from_axis_angle(np.array([0.0, 0, 1]), np.radians(-45.0)), 1e-12)
    # -b is the same rotation: identical result
    assert_same_rotation(quat.slerp(a, -b, np.array(0.5)), mid, 1e-12)
    # a and -a: the same rotation all the way
    assert_same_rotation(quat.slerp(b, -b, np.linspace(0, 1, 5)), np.broadcast_to(b, (5, 4)), 1e-12)


def test_slerp_nearly_equal_inputs():
    """Quaternions 1e-9 rad apart interpolate linearly without dividing by ~0."""
    a = quat.from_rotvec(np.array([0.3, 0.2, 0.1]))
    b = quat.mul(a, quat.from_rotvec(np.array([0.0, 0, 1e-9])))
    mid = quat.slerp(a, b, np.array(0.5))
    assert np.all(np.isfinite(mid))
    assert_same_rotation(mid, quat.mul(a, quat.from_rotvec(np.array([0.0, 0, 5e-10]))), 1e-15)


# -- make_continuous -------------------------------------------------------------------------------
@PROPS
@given(
    q=hnp.arrays(
        np.float64, st.tuples(st.integers(2, 12), st.integers(1, 3), st.just(4)), elements=finite
    ),
    axis=st.sampled_from([0, 1]),
)
def test_make_continuous_one_hemisphere_same_rotations(q, axis):
    """Consecutive quaternions along the time axis end with dot >= 0; each is +-its input."""
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    assume(np.all(n > 1e-3))
    q = q / n
    if axis == 1:
        q = np.swapaxes(q, 0, 1)  # time on axis 1: [J, F, 4]
    original = q.copy()
    out = quat.make_continuous(q, axis=axis)
    np.testing.assert_array_equal(q, original)  # input untouched
    assert out.shape == q.shape
    t_first = np.moveaxis(out, axis, 0)
    assert np.all(np.sum(t_first[1:] * t_first[:-1], axis=-1) >= 0)
    sign = np.sum(out * original, axis=-1, keepdims=True)
    np.testing.assert_allclose(np.abs(sign), 1.0, rtol=1e-12)
    np.testing.assert_array_equal(out, np.sign(sign) * original)
    np.testing.assert_array_equal(np.moveaxis(out, axis, 0)[0], np.moveaxis(original, axis, 0)[0])


def test_make_continuous_by_hand():
    """A sequence q, -q, q', -q' becomes q, q, q', q' (flips accumulate)."""
    a = quat.from_rotvec(np.array([0.1, 0, 0]))
    b = quat.from_rotvec(np.array([0.2, 0, 0]))
    seq = np.stack([a, -a, b, -b, -b])
    np.testing.assert_array_equal(quat.make_continuous(seq), np.stack([a, a, b, b, b]))
