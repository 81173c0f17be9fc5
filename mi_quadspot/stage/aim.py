"""Aiming a fixture at its focus: pan and tilt within the GDTF ranges for a moving head, the whole unit turned for a fixed one.

Frames are 4x4 NumPy matrices in world metres: ``world`` places the fixture
(MVR), each :class:`mi_quadspot.stage.gdtf.BeamChain` its beam below it; a beam
leaves along its frame's -Z.  :func:`aim_at` is what the MVR reader calls.
"""

import math

import numpy as np

from .. import frames

__all__ = ['aim_at', 'solve_pan_tilt', 'turn_unit', 'beam_axis', 'miss', 'FOCUS_TOLERANCE']

#: A focus counts as reached when the beam axis passes within this angle of it (degrees).
FOCUS_TOLERANCE = 0.5


def aim_at(world, chains, focus, pan, tilt):
    """A fixture's beams aimed at ``focus`` (world metres) from its stored ``pan`` and ``tilt``.

    Beams below Pan/Tilt axes (``chain.axes()``) are turned by those axes,
    within their ranges (``'pan/tilt'``; the search follows the beam nearest
    the beams' mean origin, the head's centre, so a 20-cell head costs as much
    as a single beam); a fixture without axes is turned as a whole about its
    MVR origin (``'unit turned'``).

    Returns → ``(aim, world, pan, tilt, warning or None)``; the warning says
    by how much a focus out of reach of the ranges is missed (more than
    :data:`FOCUS_TOLERANCE`).
    """
    axes = {}
    for chain in chains:
        axes.update(chain.axes())
    if not axes:
        return 'unit turned', turn_unit(world, chains, focus), pan, tilt, None
    origins = np.array([c.transform(pan, tilt)[:3, 3] for c in chains])
    centre = chains[int(np.argmin(np.linalg.norm(origins - origins.mean(axis=0), axis=1)))]
    pan, tilt, missed = solve_pan_tilt(world, [centre], axes, focus, pan, tilt)
    warning = None
    if missed > FOCUS_TOLERANCE:
        warning = (f'focus out of reach of the pan/tilt ranges '
                   f'{ {k: list(v) for k, v in axes.items()} }: the beam misses it by {missed:.3g} degrees')
    return 'pan/tilt', world, pan, tilt, warning


def beam_axis(world, chains, pan, tilt):
    """Mean origin and unit axis of a fixture's beams with ``world`` and pan/tilt."""
    placed = [world @ c.transform(pan, tilt) for c in chains]
    origin = np.mean([f[:3, 3] for f in placed], axis=0)
    axis = np.sum([-f[:3, 2] / np.linalg.norm(f[:3, 2]) for f in placed], axis=0)
    return origin, axis / np.linalg.norm(axis)


def miss(world, chains, pan, tilt, focus):
    """The angle (degrees) between the beams' mean axis and the direction to ``focus``."""
    origin, axis = beam_axis(world, chains, pan, tilt)
    to = focus - origin
    norm = np.linalg.norm(to)
    if norm == 0:
        return 0.0
    return math.degrees(math.acos(max(-1.0, min(1.0, float(axis @ to) / norm))))


def solve_pan_tilt(world, chains, axes, focus, pan0, tilt0):
    """Pan and tilt (degrees, within the GDTF ranges) aiming the beams at ``focus``: a grid search
    over the ranges refined three times; among equal misses the one nearest the stored pan/tilt.

    Returns → ``(pan, tilt, miss in degrees)``.
    """
    ranges = {k: axes.get(k, (0.0, 0.0)) for k in ('pan', 'tilt')}
    p_lo, p_hi = ranges['pan']
    t_lo, t_hi = ranges['tilt']

    def cost(p, t):
        return miss(world, chains, p, t, focus) + 1e-4 * (abs(p - pan0) + abs(t - tilt0))

    def grid(lo, hi, step):
        n = max(1, int(math.ceil((hi - lo) / step)))
        return np.linspace(lo, hi, n + 1) if hi > lo else np.array([lo])

    best = (cost(min(max(pan0, p_lo), p_hi), min(max(tilt0, t_lo), t_hi)),
            min(max(pan0, p_lo), p_hi), min(max(tilt0, t_lo), t_hi))
    for p in grid(p_lo, p_hi, 5.0):
        for t in grid(t_lo, t_hi, 5.0):
            c = cost(p, t)
            if c < best[0]:
                best = (c, p, t)
    step = 5.0
    for _ in range(4):
        _, pc, tc = best
        # An axis without range (a fixture with tilt only, say) is not searched.
        pans = np.unique(np.clip(pc + step * np.linspace(-1, 1, 11), p_lo, p_hi))
        tilts = np.unique(np.clip(tc + step * np.linspace(-1, 1, 11), t_lo, t_hi))
        for p in pans:
            for t in tilts:
                c = cost(p, t)
                if c < best[0]:
                    best = (c, float(p), float(t))
        step /= 5.0
    _, pan, tilt = best
    return float(pan), float(tilt), miss(world, chains, pan, tilt, focus)


def turn_unit(world, chains, focus):
    """``world`` turned about the fixture's MVR origin so that its beams point at ``focus``.

    The beams' origin moves as the unit turns: a few fixed-point steps.
    """
    pivot = world[:3, 3].copy()
    for _ in range(6):
        origin, axis = beam_axis(world, chains, 0.0, 0.0)
        target = focus - origin
        if np.linalg.norm(target) == 0:
            break
        turn = np.eye(4)
        turn[:3, :3] = frames.rotation_between(axis, target / np.linalg.norm(target))
        turn[:3, 3] = pivot - turn[:3, :3] @ pivot
        world = turn @ world
    return world
