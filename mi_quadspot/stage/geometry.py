"""Meshes of a stage plot through trimesh: glTF/glb models to Z-up metres, merged per material.

Units and axes (MVR 1.5 and GDTF 1.2): glTF models are in metres with Y up,
MVR and GDTF frames Z up, so a glTF point ``(x, y, z)`` is ``(x, -z, y)`` in
the object's frame (a +90 degree turn about X). 3DS models (millimetres, Z up)
need a reader trimesh does not have; they are skipped with one warning per plot.
"""

import io
from dataclasses import dataclass

import numpy as np

__all__ = ['Mesh', 'load_mesh', 'MeshError', 'UnsupportedFormat', 'first_hit', 'cylinder', 'GLTF_TO_Z_UP', 'merge', 'box', 'write_ply',
           'READABLE']

#: Extensions trimesh reads here.
READABLE = ('glb', 'gltf')

#: glTF (Y up) to MVR/GDTF (Z up): rotation by +90 degrees about X.
GLTF_TO_Z_UP = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])


class MeshError(ValueError):
    """A model file that cannot be read."""


class UnsupportedFormat(MeshError):
    """A model in a format no reader here reads (``ext``: its extension)."""

    def __init__(self, ext):
        super().__init__(f'.{ext} models are not read (trimesh reads {", ".join(READABLE)})')
        self.ext = ext


@dataclass
class Mesh:
    """Triangles in metres: ``vertices`` (N, 3) float64, ``faces`` (M, 3) int64."""
    vertices: np.ndarray
    faces: np.ndarray

    def transformed(self, matrix):
        """This mesh with ``matrix`` (4x4) applied to its vertices."""
        v = self.vertices @ matrix[:3, :3].T + matrix[:3, 3]
        return Mesh(v, self.faces)

    @property
    def bounds(self):
        return np.array([self.vertices.min(axis=0), self.vertices.max(axis=0)])


def load_mesh(data, ext):
    """A :class:`Mesh` (object frame, Z up, metres) from model bytes ``data`` with extension ``ext``.

    Raises MeshError for a format trimesh cannot read or a broken file.
    """
    ext = ext.lower().lstrip('.')
    if ext not in READABLE:
        raise UnsupportedFormat(ext)
    import trimesh
    try:
        scene = trimesh.load(io.BytesIO(data), file_type=ext, force='scene')
        parts = [g for g in scene.dump() if isinstance(g, trimesh.Trimesh) and len(g.faces)]
    except Exception as error:  # trimesh raises many kinds on broken files
        raise MeshError(f'cannot read the .{ext} model: {type(error).__name__}: {error}') from error
    if not parts:
        raise MeshError(f'the .{ext} model has no triangles')
    mesh = merge([Mesh(np.asarray(p.vertices, dtype=np.float64), np.asarray(p.faces, dtype=np.int64))
                  for p in parts])
    return mesh.transformed(GLTF_TO_Z_UP)


def merge(meshes):
    """One :class:`Mesh` of several (faces renumbered)."""
    meshes = [m for m in meshes if len(m.faces)]
    if not meshes:
        return Mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    return Mesh(np.concatenate([m.vertices for m in meshes]),
                np.concatenate([m.faces + o for m, o in zip(meshes, offsets)]))


def box(size):
    """An axis-aligned box of ``size`` (x, y, z), centred on the origin (GDTF primitive ``Cube``)."""
    import trimesh
    b = trimesh.creation.box(extents=size)
    return Mesh(np.asarray(b.vertices, dtype=np.float64), np.asarray(b.faces, dtype=np.int64))


def cylinder(diameter, height):
    """A Z-axis cylinder of ``diameter`` and ``height``, centred (GDTF primitive ``Cylinder``)."""
    import trimesh
    c = trimesh.creation.cylinder(radius=0.5 * diameter, height=height, sections=24)
    return Mesh(np.asarray(c.vertices, dtype=np.float64), np.asarray(c.faces, dtype=np.int64))


def write_ply(path, mesh):
    """Write ``mesh`` as a binary little-endian PLY (float32 positions, no normals: Mitsuba's
    ``face_normals`` shading) that Mitsuba's ``ply`` plugin reads."""
    v = np.ascontiguousarray(mesh.vertices, dtype='<f4')
    f = np.empty(len(mesh.faces), dtype=[('n', 'u1'), ('i', '<i4', (3,))])
    f['n'] = 3
    f['i'] = mesh.faces
    header = (f'ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\n'
              f'property float x\nproperty float y\nproperty float z\n'
              f'element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n')
    with open(path, 'wb') as out:
        out.write(header.encode('ascii'))
        out.write(v.tobytes())
        out.write(f.tobytes())
    return path


def first_hit(mesh, origin, direction, t_max=np.inf):
    """Distance along the ray ``origin + t direction`` (t > 1e-6) to the nearest triangle of ``mesh``
    within ``t_max``, or None (Moeller-Trumbore on every triangle at once)."""
    if not len(mesh.faces):
        return None
    tri = mesh.vertices[mesh.faces]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    d = np.asarray(direction, dtype=np.float64)
    p = np.cross(d, e2)
    det = np.einsum('ij,ij->i', e1, p)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = np.asarray(origin, dtype=np.float64) - tri[:, 0]
    u = np.einsum('ij,ij->i', s, p) * inv
    q = np.cross(s, e1)
    v = (q @ d) * inv
    t = np.einsum('ij,ij->i', e2, q) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-6) & (t < t_max)
    return float(t[hit].min()) if hit.any() else None
