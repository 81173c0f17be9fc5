"""Light selection for a rig: which fixture a shadow ray goes to, as one interface with one class per strategy.

In the manner of pbrt-v4's ``LightSampler`` (``Sample``/``PMF`` side by side): every
strategy is a :class:`Selection` with

- ``sample(point, sample, active) -> (index, pmf)``: a fixture for the shading point
  ``point`` (:class:`Point`) from the variates ``sample`` (``mi.Point2f``), and its
  probability (0 where no fixture is chosen: a point no beam reaches);
- ``pmf(point, index, active) -> Float``: the probability that ``sample`` chooses
  ``index`` at ``point``.

Shadow rays (``QuadRig.sample_direction``), the rig's ``select_fixture`` and
``selection_pdf`` and the tests all call these two. A strategy whose choice is resampled
(:mod:`.cells`) returns with ``sample`` its *effective* probability, whose reciprocal
weighs an unbiased estimate (``E[g(I) / pmf] = sum of g_i`` over the fixtures that light
the point); its exact marginal has no closed form, so it has ``marginal = False`` and its
``pmf`` raises. :data:`STRATEGIES` is the one table of the strategies a user names
(``sampler=...``); :func:`resolve` gives ``auto``'s choice and the ``tree`` alias.
``sample_ray`` chooses by flux (:class:`.power.Power`, same interface without a point).

The importance of fixture ``i`` at a point is the luminance of its exact unoccluded
contribution, ``I_i D_i(w) / r^2`` times ``|cos|`` to the surface normal (none for a
medium interaction): :class:`Importance`, which every strategy reads.
"""

import drjit as dr
import mitsuba as mi

from ... import profiles
from . import reservoir

__all__ = ['Point', 'Importance', 'Selection', 'STRATEGIES', 'ALIASES', 'NAMES', 'resolve', 'make',
           'EXACT_MAX_FIXTURES', 'GRID_MIN_FIXTURES']

#: ``sampler="auto"`` without the scene's box (no attach_scene): the exact selection up to this
#: many fixtures, resampled BVH walks above. The tree alone (no box) had 1.5-24x the exact
#: selection's noise at equal samples on random rigs (benchmarks/bench_rig.py) and cost 0.8-4.5x
#: less time, so exact wins at equal time where its cost per sample is still tolerable.
EXACT_MAX_FIXTURES = 1000
#: ... with the scene's box: the resampled light grid from this many fixtures up. It chooses as
#: the exact selection does (the same noise) at 0.90x its time at 10 fixtures, 0.73x at 100,
#: 0.32x at 3000, and 1.04x at 2 (benchmarks/bench_rig.py, quick).
GRID_MIN_FIXTURES = 10


class Point:
    """A shading point: position ``p`` (Point3f), normal ``n`` (Vector3f) and ``has_n`` (Bool;
    medium interactions carry no normal, and then no cosine enters the importance)."""

    def __init__(self, p, n, has_n):
        self.p, self.n, self.has_n = p, n, has_n

    @classmethod
    def of(cls, it):
        """The point of a Mitsuba interaction ``it`` (surface or medium)."""
        n = mi.Vector3f(it.n)
        return cls(it.p, n, dr.squared_norm(n) > 0)


class Importance:
    """The luminance of each fixture's exact contribution at a point, from a rig's detached tables.

    Parameter ``families`` (list of :class:`..tables.Family`), ``tables`` (dict of opaque
    kernel tables: ``kind`` UInt32, ``lum`` Float (luminance of the axis intensity, W/sr),
    ``position`` Point3f, ``axis`` Vector3f, ``to_local`` Matrix3f, ``by_family`` UInt32 (all
    fixtures sorted by family), ``family_start`` UInt32 (family ``g`` at
    ``by_family[family_start[g]:family_start[g + 1]]``)), ``similar`` (bool: every to_world is a
    rotation times a uniform scale, so a rotationally symmetric profile needs the angle to the
    world beam axis only).
    """

    def __init__(self, families, tables, similar):
        self.families, self.tables, self.similar = families, tables, similar

    def falloff(self, fam, i, to_point, r2):
        """``D`` of fixture ``i`` toward world vector ``to_point`` (squared length ``r2``), by family
        ``fam``'s precomputed profile, or (``fam`` None) by each lane's family: every family's
        ``D`` and the lane's selected, cheaper here than a symbolic call (``dr.switch``), whose
        calls inside the loops cost 1.3x this (bench_rig, 3000 fixtures)."""
        families = self.families if fam is None else [fam]
        u = d = None
        if any(f.measured is None for f in families) and self.similar:
            # Rotationally symmetric: D of the angle to the beam axis, its sine from the cross
            # product (accurate near the axis, where 1 - cos is not), 6 gathers fewer than a frame.
            axis = dr.gather(mi.Vector3f, self.tables['axis'], i)
            inv_r = dr.rsqrt(r2)
            u = profiles.versine(dr.norm(dr.cross(axis, to_point)) * inv_r, 0.0, dr.dot(axis, to_point) * inv_r)
        if any(f.measured is not None or not self.similar for f in families):
            d = dr.normalize(dr.gather(mi.Matrix3f, self.tables['to_local'], i) @ to_point)
        kind = dr.gather(mi.UInt32, self.tables['kind'], i) if len(families) > 1 else None
        out = mi.Float(0.0)
        for g, family in enumerate(families):
            prof = family.at(i)
            value = mi.Float(prof.value(u) if family.measured is None and self.similar
                             else prof.value_direction(d.x, d.y, d.z))
            out = value if kind is None else dr.select(kind == g, value, out)
        return out

    def exact(self, j, point, active, fam=None, weighted=True):
        """Luminance of fixture ``j``'s exact contribution at ``point``: I D / r^2, times |cos| to its normal.

        ``fam``: the family of every lane's ``j``, when the caller knows it (a segment's).
        ``weighted=False``: without the fixture's luminance ``lum`` (the geometry alone, ``D |cos| /
        r^2``, which an update of the intensities leaves as it is).
        """
        to_point = mi.Vector3f(point.p - dr.gather(mi.Point3f, self.tables['position'], j, active))
        r2 = dr.squared_norm(to_point)
        falloff = self.falloff(fam, dr.select(active, j, 0), to_point, r2)
        cos = dr.select(point.has_n, dr.abs(dr.dot(point.n, to_point)) * dr.rsqrt(r2), 1.0)
        if weighted:
            falloff = dr.gather(mi.Float, self.tables['lum'], j, active) * falloff
        return dr.select(active & (r2 > 0), falloff * cos / r2, 0.0)

    def all_fixtures(self, active):
        """The segments (see :func:`reservoir.scan`) of every fixture, one per family."""
        out = []
        for g, fam in enumerate(self.families):
            at = mi.UInt32(g)
            first = dr.gather(mi.UInt32, self.tables['family_start'], at, active)
            count = dr.gather(mi.UInt32, self.tables['family_start'], at + 1, active) - first
            out.append((fam, self.tables['by_family'], first, dr.select(active, count, 0)))
        return out

    def choose(self, point, sample, active, segments):
        """A fixture of ``segments`` with probability importance / total over them: (index, pmf)."""
        total, chosen, w_chosen = reservoir.scan(self, point, active, segments, sample)
        valid = active & (total > 0) & (w_chosen > 0)
        return chosen, dr.select(valid, w_chosen / dr.select(valid, total, 1.0), 0.0)

    def share(self, index, point, active, segments):
        """The probability :meth:`choose` gives ``index`` (which must be one of ``segments``'s fixtures)."""
        total = reservoir.scan(self, point, active, segments)[0]
        w = self.exact(index, point, active)
        return dr.select(active & (total > 0), w / dr.select(total > 0, total, 1.0), 0.0)


class Selection:
    """The interface of a light-selection strategy (one subclass per strategy, named in :data:`STRATEGIES`).

    ``marginal`` (bool): whether ``pmf`` is the exact probability of ``sample``'s choice.
    ``needs_box`` (bool): whether it uses the scene's box (the light grid; attach_scene).

    Room for the haze integrator (not implemented by these strategies):
    ``sample_segment(origin, direction, tmax, u, active) -> (index, pmf)`` chooses a fixture by
    its contribution along the ray segment ``origin + t direction``, ``0 <= t <= tmax``
    (``direction`` unit, world space), and ``pmf_segment(origin, direction, tmax, index, active)``
    is its probability. They must satisfy: ``pmf_segment`` > 0 for every fixture whose outer
    cone (``beam_cones()['cos_cutoff']``) meets the segment, so that the estimate
    ``fixture_intensity(...) / pmf`` is unbiased; the pmfs sum to 1 over the fixtures (or to 0
    where no cone meets the segment, where ``sample_segment`` returns pmf 0); frequencies of
    ``sample_segment`` equal ``pmf_segment`` (the chi-square test of tests/emitters/test_quadrig.py
    runs over every strategy that offers it); the choice carries no derivative. (``quadvolpath``
    has its segment query in :mod:`mi_quadspot.integrators.beamtree`: one light tree, built by
    :func:`.bvh.build_light_tree`, over the fixtures of every beam emitter of a scene.)
    """

    marginal = True
    needs_box = False

    def sample(self, point, sample, active):
        raise NotImplementedError

    def pmf(self, point, index, active):
        raise NotImplementedError

    def sample_segment(self, origin, direction, tmax, u, active=True):
        raise NotImplementedError(f"light selection '{self.name}' has no segment query (sample_segment)")

    def pmf_segment(self, origin, direction, tmax, index, active=True):
        raise NotImplementedError(f"light selection '{self.name}' has no segment query (pmf_segment)")


#: Earlier names of strategies, still accepted: ``tree`` was the resampled grid (the grid in the
#: scene's box, BVH walks outside it, resampling in long cells).
ALIASES = {'tree': 'resampled'}


def resolve(name, count, has_box):
    """The strategy's name for ``sampler = name``: ``auto`` picks by the rig's size and whether the
    scene's box is known (the resampled grid from ``GRID_MIN_FIXTURES`` fixtures up with the box,
    else exact up to ``EXACT_MAX_FIXTURES``); an alias its strategy; other names stay."""
    name = ALIASES.get(name, name)
    if name != 'auto':
        return name
    if has_box:
        return 'resampled' if count >= GRID_MIN_FIXTURES else 'exact'
    return 'exact' if count <= EXACT_MAX_FIXTURES else 'resampled'


def make(name, importance, tree, grid):
    """The strategy object named ``name`` (a resolved name) over the rig's ``importance``,
    light tree (:class:`.bvh.LightTree`) and light grid (:class:`.grid.LightGrid`, or None)."""
    return STRATEGIES[name](importance, tree, grid)


# The strategies, one module each (they derive from Selection above).
from .exact import Exact  # noqa: E402
from .bvh import BVHSelection  # noqa: E402
from .grid import GridSelection  # noqa: E402
from .cells import ResampledGrid  # noqa: E402

#: Names a user gives (``sampler``) -> the strategy class: the one table.
STRATEGIES = {cls.name: cls for cls in (Exact, BVHSelection, GridSelection, ResampledGrid)}
#: Every name ``sampler`` accepts.
NAMES = ('auto',) + tuple(STRATEGIES) + tuple(ALIASES)
