"""mi_quadspot.frames: rotations, the polar decomposition, quaternions and slerp.

References, written here and not taken from the module: Rodrigues' rotation
formula from an axis and an angle, ``R = cos(a) I + sin(a) [k]x + (1 - cos(a)) k k^T``;
the unit quaternion of that rotation, ``(cos(a/2), sin(a/2) k)``; and the defining
properties of a polar decomposition (a proper orthonormal factor times a symmetric
one that is positive definite where the matrix does not mirror).
"""

import math

import numpy as np
import pytest

from mi_quadspot import frames

AXES = {'x': [1.0, 0, 0], 'y': [0, 1.0, 0], 'z': [0, 0, 1.0]}


def rodrigues(axis, degrees):
    """3x3 rotation about the unit vector ``axis`` by ``degrees`` (Rodrigues' formula)."""
    k = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    a = math.radians(degrees)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return math.cos(a) * np.eye(3) + math.sin(a) * cross + (1 - math.cos(a)) * np.outer(k, k)


def axis_angle_quaternion(axis, degrees):
    k = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    a = math.radians(degrees)
    return np.concatenate([[math.cos(a / 2)], math.sin(a / 2) * k])


def random_axes(count, seed):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(count, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True), rng.uniform(-180, 180, count)


@pytest.mark.parametrize('axis', 'xyz')
@pytest.mark.parametrize('degrees', [0.0, 30.0, -75.0, 90.0, 180.0, 271.5])
def test_axis_rotation_is_rodrigues(axis, degrees):
    """Reference: Rodrigues' formula about the unit axis; the 4x4 has no translation."""
    m = frames.rotation(axis, degrees)
    assert m.shape == (4, 4) and np.allclose(m[3], [0, 0, 0, 1]) and np.allclose(m[:3, 3], 0)
    assert np.allclose(m[:3, :3], rodrigues(AXES[axis], degrees), atol=1e-14), (axis, degrees, m)


def test_polar_decomposition_recovers_rotation_and_stretch():
    """Reference: M = R S built here from a Rodrigues rotation R and a symmetric positive definite S."""
    rng = np.random.default_rng(5)
    axes, angles = random_axes(40, 6)
    for axis, angle in zip(axes, angles):
        r = rodrigues(axis, angle)
        a = rng.normal(size=(3, 3))
        s = a @ a.T + 0.5 * np.eye(3)
        rotation, stretch = frames.polar(r @ s)
        assert np.allclose(rotation, r, atol=1e-9) and np.allclose(stretch, s, atol=1e-9), (axis, angle)
        assert np.allclose(frames.nearest_rotation(2.5 * r), r, atol=1e-12)


def test_polar_of_a_mirror_keeps_the_rotation_proper():
    """Reference: a mirrored matrix (det < 0) is a proper rotation times a symmetric factor with det < 0."""
    axes, angles = random_axes(20, 7)
    for axis, angle in zip(axes, angles):
        m = rodrigues(axis, angle) @ np.diag([1.0, 2.0, -0.5])
        rotation, stretch = frames.polar(m)
        assert np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
        assert abs(np.linalg.det(rotation) - 1) < 1e-12 and np.linalg.det(stretch) < 0
        assert np.allclose(stretch, stretch.T, atol=1e-12) and np.allclose(rotation @ stretch, m, atol=1e-12)


def test_rotation_between_is_the_rotation_about_the_common_normal():
    """Reference: Rodrigues about a x b by the angle acos(a . b); opposite vectors: a proper half turn."""
    rng = np.random.default_rng(8)
    for _ in range(40):
        a, b = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
        expected = rodrigues(np.cross(a, b), math.degrees(math.acos(float(a @ b))))
        assert np.allclose(frames.rotation_between(a, b), expected, atol=1e-9), (a, b)
    for a in (np.array([1.0, 0, 0]), np.array([0, 0.6, -0.8])):
        r = frames.rotation_between(a, -a)
        assert np.allclose(r @ a, -a, atol=1e-12) and np.allclose(r @ r.T, np.eye(3), atol=1e-12)
        assert abs(np.linalg.det(r) - 1) < 1e-12


def test_quaternion_is_the_axis_angle_quaternion_and_round_trips():
    """Reference: (cos(a/2), sin(a/2) k) up to its sign, half turns (trace -1) included."""
    axes, angles = random_axes(60, 9)
    cases = list(zip(axes, angles)) + [(AXES[k], 180.0) for k in 'xyz'] + [([1.0, 1, 0], 180.0)]
    for axis, angle in cases:
        r = rodrigues(axis, angle)
        q = frames.quaternion(r)
        expected = axis_angle_quaternion(axis, angle)
        assert min(np.abs(q - expected).max(), np.abs(q + expected).max()) < 1e-12, (axis, angle, q)
        assert np.allclose(frames.quaternion_matrix(q), r, atol=1e-12)


@pytest.mark.parametrize('t', [0.0, 0.25, 0.5, 1.0])
def test_slerp_turns_at_a_constant_rate_the_shorter_way(t):
    """Reference: about one axis, slerp from angle a0 to a1 is the rotation by a0 + t (a1 - a0);
    q1 and -q1 (the same rotation) give the same path; nearly equal ends stay unit length."""
    axis = [0.3, -0.5, 0.8]
    q0, q1 = axis_angle_quaternion(axis, 10.0), axis_angle_quaternion(axis, 130.0)
    expected = rodrigues(axis, 10.0 + t * 120.0)
    for end in (q1, -q1):
        assert np.allclose(frames.quaternion_matrix(frames.slerp(q0, end, t)), expected, atol=1e-12)
    near = frames.slerp(q0, axis_angle_quaternion(axis, 10.5), t)
    assert abs(np.linalg.norm(near) - 1) < 1e-12
    assert np.allclose(frames.quaternion_matrix(near), rodrigues(axis, 10.0 + 0.5 * t), atol=1e-6)
