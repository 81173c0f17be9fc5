"""Rotations and frames on NumPy: axis rotations, the polar decomposition, the rotation between two directions, quaternions.

The one home of the frame arithmetic of the stage plots (GDTF geometry
chains, MVR matrices, aiming) and of the batch looks (pan, tilt, transform
fades).  Matrices act on column vectors; rotations are right-handed; angles
are in degrees where a user gives them.  Knows nothing of Mitsuba or Dr.Jit.
"""

import math

import numpy as np

__all__ = ['rotation', 'polar', 'nearest_rotation', 'rotation_between', 'quaternion', 'quaternion_matrix',
           'slerp']

#: The two axes a rotation about x, y or z turns into each other, in the right-handed order.
_PLANES = {'x': (1, 2), 'y': (2, 0), 'z': (0, 1)}


def rotation(axis, degrees):
    """4x4 rotation about the x, y or z axis by ``degrees`` (right-handed: x turns toward y about z).

    Parameter ``axis`` (str): ``'x'``, ``'y'`` or ``'z'``.  Parameter ``degrees``: a number, or an
    array of n angles (the n rotations at once).  Returns → (4, 4) float array, or (n, 4, 4).
    """
    if np.ndim(degrees) == 0:
        c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    else:
        c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    m = np.tile(np.eye(4), np.shape(c) + (1, 1))
    i, j = _PLANES[axis]
    m[..., i, i], m[..., i, j], m[..., j, i], m[..., j, j] = c, -s, s, c
    return m


def polar(m):
    """The polar decomposition ``m = rotation @ stretch`` of a 3x3 matrix, by its SVD ``u s vt``.

    ``rotation = u vt`` is the rotation nearest to ``m`` (Frobenius norm); where
    ``m`` mirrors (``det < 0``) the mirror is kept in the stretch, so that
    ``rotation`` is always proper (``det = +1``). ``m`` may also be a stack
    (..., 3, 3), each decomposed alike.
    Returns → ``(rotation, stretch)``, two arrays of ``m``'s shape.
    """
    m = np.asarray(m, dtype=np.float64)
    u, _, vt = np.linalg.svd(m)
    flip = np.linalg.det(u @ vt) < 0
    u[..., -1] *= np.where(flip, -1.0, 1.0)[..., None]
    r = u @ vt
    return r, np.swapaxes(r, -1, -2) @ m


def nearest_rotation(m):
    """The proper rotation nearest to a 3x3 matrix ``m`` (or to each of a stack (..., 3, 3)):
    :func:`polar`'s rotation, a placement matrix with a scale or a small skew made orthonormal."""
    return polar(m)[0]


def rotation_between(a, b):
    """The smallest rotation (3x3) taking unit vector ``a`` to unit vector ``b`` (Rodrigues' formula
    with ``k = [a x b]_x``: ``I + k + k^2 / (1 + a.b)``); half a turn about an axis normal to ``a``
    when they are opposite.  Assumes both are normalised."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    v = np.cross(a, b)
    c = float(a @ b)
    if c < -1 + 1e-12:
        n = np.cross(a, [1.0, 0, 0])
        if np.linalg.norm(n) < 1e-6:
            n = np.cross(a, [0, 1.0, 0])
        n /= np.linalg.norm(n)
        return 2 * np.outer(n, n) - np.eye(3)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1 + c)


def quaternion(r):
    """Unit quaternion ``(w, x, y, z)`` of a 3x3 rotation matrix (Shepperd's method: the largest
    component first, so no division by a small number).  Returns → (4,) array."""
    r = np.asarray(r, dtype=np.float64)
    trace = np.trace(r)
    k = int(np.argmax([trace, r[0, 0], r[1, 1], r[2, 2]]))
    if k == 0:
        w = math.sqrt(1 + trace) / 2
        q = [w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w)]
    else:
        i, j, m = k - 1, k % 3, (k + 1) % 3
        v = math.sqrt(1 + 2 * r[i, i] - trace) / 2
        q = [0.0] * 4
        q[0] = (r[m, j] - r[j, m]) / (4 * v)
        q[1 + i] = v
        q[1 + j] = (r[j, i] + r[i, j]) / (4 * v)
        q[1 + m] = (r[m, i] + r[i, m]) / (4 * v)
    return np.array(q)


def quaternion_matrix(q):
    """The 3x3 rotation of a quaternion ``(w, x, y, z)`` (normalised first); inverse of :func:`quaternion`."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def slerp(q0, q1, t):
    """Spherical linear interpolation of unit quaternions at ``t`` in [0, 1], the shorter way round
    (``q`` and ``-q`` are one rotation); linear and renormalised where they nearly coincide
    (``q0.q1 > 0.9995``, where ``sin`` of their angle loses its digits).  Returns → (4,) array."""
    q0, q1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
    dot = float(q0 @ q1)
    if dot < 0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0 + t * (q1 - q0)
        return q / np.linalg.norm(q)
    angle = math.acos(dot)
    return (math.sin((1 - t) * angle) * q0 + math.sin(t * angle) * q1) / math.sin(angle)
