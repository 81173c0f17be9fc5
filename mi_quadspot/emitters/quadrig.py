"""The ``quadrig`` emitter: a lighting rig of many quadspot fixtures in one Mitsuba emitter, with many-light sampling.

Every fixture's parameters are entries of Dr.Jit arrays gathered by the
fixture's index (:mod:`.tables`), so the traced kernels do not grow with the
number of fixtures, and ``params.update()`` of any array reruns the same
kernels. The fixtures come from a table (:func:`rig_dict`; the records of
:mod:`.fixture`) or from nested quadspots. ``sample_direction`` chooses one
fixture per shadow ray by a light-selection strategy of :mod:`.selection`
(``exact``, ``grid``, ``bvh``, ``resampled``); ``sample_ray`` chooses one in
proportion to its flux. See :class:`QuadRig` for the user documentation.
"""

import json
import math
import warnings

import drjit as dr
import mitsuba as mi
import numpy as np

from .. import profiles
from ..names import did_you_mean
from ..profiles import ANGLE_PARAMETERS, ProfileError
from . import selection
from .delta import DeltaLight
from .fixture import (Fixture, linear_inverse, check_intensity, check_power, check_sampling_weight,
                      check_to_world, gobo_uv)
from ..profiles import check_representable
from ..xp import FLOAT32_MAX
from .quadspot import cutoff_band, cutoff_edge
from .selection.bvh import LightTree
from .selection.grid import LightGrid
from .selection.power import Power
from .tables import SAFE_ANGLES, Family, family_key, per_family, table, upload
from .wheel import OPEN, WHEEL_KEYS, GoboWheel, check_slots

__all__ = ['QuadRig', 'rig_dict', 'quadspot_dicts', 'fixture_records', 'attach_scene', 'is_rig']

#: The plain-valued properties a quadrig reads (its fixtures: the ``fixtures`` table, nested
#: quadspot objects, and the textures the table's rows name).
KNOWN_PARAMETERS = ('sampler', 'sampling_weight', 'fixtures', 'gobo_tiles')
#: Widening of each fixture's outer cone in the light tree and grid (radians: relative, absolute),
#: so that float32 rounding of the cone test never gives zero importance where a beam still lights.
CONE_MARGIN = (1e-3, 1e-3)
#: The prefix of the rig's properties that hold its table's textures (gobos).
TEXTURE_PREFIX = 'texture_'
#: The rig's property that holds its gobo wheel's slot images (:mod:`.wheel`).
WHEEL_ATLAS = 'gobo_atlas'

# Names that moved with the selection's split (issue 17); importable from here for one release.
_MOVED = {'build_light_tree': ('selection.bvh', 'build_light_tree'),
          'build_light_grid': ('selection.grid', 'build_light_grid'),
          'TREE_CLUSTER': ('selection.bvh', 'TREE_CLUSTER'), 'TREE_CONES': ('selection.bvh', 'TREE_CONES'),
          'TREE_CANDIDATES': ('selection.bvh', 'TREE_CANDIDATES'),
          'CELL_EXACT_MAX': ('selection.cells', 'CELL_EXACT_MAX'),
          'CELL_CANDIDATES': ('selection.cells', 'CELL_CANDIDATES'),
          'CELL_FLOOR': ('selection.cells', 'CELL_FLOOR'), 'GRID_CELLS': ('selection.grid', 'GRID_CELLS'),
          'EXACT_MAX_FIXTURES': ('selection', 'EXACT_MAX_FIXTURES'),
          'GRID_MIN_FIXTURES': ('selection', 'GRID_MIN_FIXTURES'), 'SAFE_ANGLES': ('tables', 'SAFE_ANGLES'),
          'SAMPLERS': ('selection', 'NAMES')}


def __getattr__(name):
    if name in _MOVED:
        import importlib
        module, attr = _MOVED[name]
        warnings.warn(f"mi_quadspot.emitters.quadrig.{name} moved to mi_quadspot.emitters.{module}.{attr}",
                      DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module(f'{__package__}.{module}'), attr)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def read_quadspot(child, name):
    """Deprecated: ``child.fixture_record(name)`` gives the :class:`.fixture.Fixture` record.

    The state of one constructed ``quadspot`` child as a dict (``name``, ``profile``,
    ``angles``, ``color``, ``power``, ``matrix``, ``measured``, ``texture``, ``fixture``).
    """
    warnings.warn("read_quadspot is deprecated: use QuadSpot.fixture_record(name)", DeprecationWarning,
                  stacklevel=2)
    f = _child_record(child, name)
    return {'name': f.name, 'profile': f.profile, 'angles': dict(f.angles), 'color': list(f.intensity),
            'power': f.power, 'matrix': f.matrix, 'measured': f.measured, 'texture': f.texture,
            'fixture': f.preset}


def _child_record(child, name):
    if not callable(getattr(child, 'fixture_record', None)):
        kind = child.class_name() if hasattr(child, 'class_name') else type(child).__name__
        raise ProfileError(f"quadrig: child '{name}' is a {kind}, not a quadspot; a rig holds "
                           f"quadspot fixtures only")
    return child.fixture_record(name)


def is_rig(emitter):
    """Whether ``emitter`` is a ``quadrig`` (a rig of per-fixture arrays): what fit and batch looks test."""
    return bool(getattr(emitter, 'IS_RIG', False))


# ---------------------------------------------------------------------------
# Building a rig from a table (the stage-plot import uses this).
# ---------------------------------------------------------------------------

def _rows(fixtures):
    """A list of per-fixture dicts from a list of dicts or a dict of equal-length columns."""
    if isinstance(fixtures, dict):
        lengths = {k: len(v) for k, v in fixtures.items()}
        if len(set(lengths.values())) > 1:
            raise ValueError(f"rig_dict: the columns differ in length: {lengths}")
        n = next(iter(lengths.values()), 0)
        return [{k: fixtures[k][i] for k in fixtures} for i in range(n)]
    return [dict(row) for row in fixtures]


def fixture_records(fixtures):
    """The :class:`.fixture.Fixture` records of a table (as :func:`rig_dict` takes it), names checked unique."""
    records, names = [], set()
    for index, row in enumerate(_rows(fixtures)):
        record = Fixture.from_row(row, index)
        if record.name in names:
            raise ValueError(f"rig_dict: fixture {index}: name = {record.name!r} must be a unique, "
                             f"non-empty string other than 'type' and 'id'")
        names.add(record.name)
        records.append(record)
    if not records:
        raise ValueError("rig_dict: no fixtures; a rig holds at least one")
    return records


def rig_dict(fixtures, rig_id=None, gobo_wheel=None):
    """A ``quadrig`` dict for :func:`mitsuba.load_dict` from a table of fixtures.

    Parameter ``fixtures``: a list of dicts, one per fixture, or a dict of
    equal-length columns (lists or arrays) with the same keys:
    ``name`` (str, unique), ``position`` ([x, y, z], world), ``direction``
    ([x, y, z], need not be normalised) or ``target`` ([x, y, z], a point the
    beam axis passes through), optional ``up`` (the fixture's local +y
    towards it; default world +z, or +y for a vertical beam), ``profile``,
    ``fixture`` (preset), ``beam_angle``/``field_angle``/``exponent``/
    ``cutoff_angle`` (full angles in degrees, as quadspot), ``intensity``
    (float or [r, g, b], W/sr on the axis) or ``power`` (W), and for
    ``profile="measured"`` ``filename`` and optional ``efficacy``;
    ``texture`` a Mitsuba texture dict (gobo). Missing or None entries are
    left to quadspot's defaults.
    Parameter ``rig_id`` (str or None): the rig's id in a scene.
    Parameter ``gobo_wheel`` (None, or ``(texture dict, tiles)`` as
    :func:`.wheel.atlas_texture` makes it): the slot images of the fixtures'
    gobo wheels, selected per fixture by the rig's ``gobo_slot`` parameter.

    Returns → dict ``{'type': 'quadrig', 'fixtures': <the table as JSON>, 'texture_<k>': <texture
    dict>, ...}``: the rig reads the table's records directly, with no quadspot built per fixture
    (:func:`quadspot_dicts` gives the same fixtures as separate quadspots).
    """
    records = fixture_records(fixtures)
    out = {'type': 'quadrig'}
    if rig_id is not None:
        out['id'] = str(rig_id)
    rows = []
    for index, record in enumerate(records):
        key = None
        if record.texture is not None:
            key = f'{TEXTURE_PREFIX}{index}'
            out[key] = record.texture
        rows.append(record.to_row(key))
    out['fixtures'] = json.dumps(rows)
    if gobo_wheel is not None:
        out[WHEEL_ATLAS], out['gobo_tiles'] = gobo_wheel[0], int(gobo_wheel[1])
    return out


def quadspot_dicts(fixtures):
    """The fixtures of a table (as :func:`rig_dict` takes it) as separate ``quadspot`` dicts: name -> dict."""
    return {record.name: record.quadspot_dict() for record in fixture_records(fixtures)}


def attach_scene(scene):
    """Give every ``quadrig`` of ``scene`` the scene's bounding box, which its light grid needs.

    Mitsuba 3.9.1 never calls a Python emitter's ``set_scene``, so a script
    that loads a scene with ``mi.load_dict``/``mi.load_file`` calls this once
    (``mi_quadspot.scene.load_scene`` does); see :meth:`QuadRig.set_scene_bounds`.

    Parameter ``scene`` (``mi.Scene``). Returns → the number of rigs (int).
    """
    rigs = [e for e in scene.emitters() if is_rig(e)]
    for rig in rigs:
        rig.set_scene_bounds(scene.bbox())
    return len(rigs)


def _cut_point(sample):
    """A selection's two variates from ``sample``: a Point2f as it is; a Float ``x`` with a second
    variate from the selection's stream seeded by ``x`` (the marginal strategies read ``x`` only)."""
    if isinstance(sample, mi.Point2f):
        return sample
    x = mi.Float(sample)
    return mi.Point2f(x, selection.reservoir.next_uniform(selection.reservoir.seed(x))[1])


def _unique_rows(rows):
    """``np.unique(rows, axis=0, return_index=True, return_inverse=True)`` of float rows (n x k), by
    one stable lexicographic sort (np.unique's axis=0 took 2-4 ms for 1500 rows of two angles):
    ``(keys, first, inverse)``, ``first`` each key's first row; rows equal as floats share a key."""
    order = np.lexsort(rows.T[::-1])
    ordered = rows[order]
    new = np.ones(len(rows), bool)
    new[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
    inverse = np.empty(len(rows), np.int64)
    inverse[order] = np.cumsum(new) - 1
    return ordered[new], order[new], inverse


class QuadRig(DeltaLight):
    r"""
    .. _emitter-quadrig:

    Lighting rig (:monosp:`quadrig`)
    --------------------------------

    Any number of ``quadspot`` fixtures as one emitter. Each fixture is a
    nested ``quadspot`` with exactly the parameters a standalone one
    takes (every profile, ``measured`` files, presets, ``power``, gobo
    textures), or a row of a table (:func:`rig_dict`); the rig holds them
    as arrays, so rendering costs about the same to trace and compile for
    3000 fixtures as for one, and chooses one fixture per shadow ray by
    where its beam falls.

    .. pluginparameters::

     * - sampler
       - |string|
       - How ``sample_direction`` chooses the fixture (:mod:`.selection`):
         ``exact`` (every fixture's exact contribution, cost ``N``),
         ``grid`` (in the scene's box, exactly among the fixtures the light
         grid lists for the point's cell, cost the length of that list;
         outside it, or before :func:`attach_scene`, one walk of a light
         tree over position and beam cones, cost ``log N``), ``bvh`` (the
         tree's walk everywhere), ``resampled`` (the grid, with cells of
         more than 128 fixtures resampled from five draws of the cell's
         distribution, and four resampled tree walks outside the box; its
         earlier name ``tree`` is accepted) or ``auto`` (``resampled`` from
         10 fixtures up once the scene's box is known, else ``exact`` up to
         1000 fixtures and ``resampled`` above). (Default: ``auto``)

     * - sampling_weight
       - |float|
       - The rig's share of the scene's emitter samples relative to the
         other emitters' weights (Mitsuba's rule: an emitter is chosen
         with probability ``weight / sum of weights``, every emitter has
         weight 1 by default). (Default: 1)

     * - (nested) quadspot
       - |emitter|
       - The fixtures, named by their ``name`` (XML) or key (dict).

     * - fixtures
       - |string|
       - The fixtures as a table (JSON rows of :meth:`.fixture.Fixture.to_row`), as
         :func:`rig_dict` writes it; its gobos are the nested textures the rows name.

     * - gobo_atlas, gobo_tiles
       - |texture|, |int|
       - A gobo wheel (:mod:`.wheel`): ``gobo_tiles`` square slot images
         stacked along ``v`` in one texture (linear transmittance; a
         ``bitmap`` with ``raw`` true), from which every fixture projects
         the slot its ``gobo_slot`` entry names, turned by its
         ``gobo_rotation``. (Default: no wheel)

    Exposed parameters, one array entry per fixture in the order of
    :meth:`fixture_names` (``<id>.beam_angle`` etc. exist when a fixture
    gives them; entries of fixtures that do not take an angle hold 0
    and must stay 0):

    - ``beam_angle``, ``field_angle``, ``exponent``, ``cutoff_angle``
      (Float, full angles in degrees / the exponent), |differentiable|
    - ``intensity`` (Color3f, W/sr on the axis; with ``power``, a colour
      factor), |differentiable|
    - ``power`` (Float, W; only for fixtures set by power, else 0),
      |differentiable|
    - ``to_world`` (AffineTransform4f, one per fixture: position and
      aim), |differentiable|
    - ``gobo_slot`` (Int32: -1 open, else a slot of ``gobo_atlas``) and
      ``gobo_rotation`` (Float, degrees about the beam axis), only with a
      gobo wheel; not differentiable

    **Sampling.** A delta light has no MIS partner, so any choice of
    fixture with a probability ``p_i > 0`` wherever fixture ``i`` lights
    the point is unbiased. ``sample_direction`` returns the weight
    ``I_i D_i(w) / r^2 / p_i`` and sets ``ds.pdf = p_i`` (0 when no
    fixture can light the point); ``eval_direction`` returns
    ``I_i D_i(w) / r^2`` for the fixture whose index ``ds.uv.x`` holds,
    so that differentiable integrators' ``eval / ds.pdf`` equals the
    weight. ``exact``: ``p_i`` proportional to ``I_i D_i / r^2 |cos|``
    (luminance, ``cos`` to the surface normal; none for medium
    interactions), the exact contribution of an unoccluded point, so the
    choice adds no variance there; ``grid`` gives the same ``p_i`` in the
    scene's box (given by :func:`attach_scene`, which
    ``mi_quadspot.scene.load_scene`` calls; Mitsuba 3.9.1 never calls a
    Python emitter's ``set_scene``). ``resampled``: ``p_i`` is the
    effective probability of the resampling. A point in no fixture's cone
    gets ``p_i = 0`` for all; a tree walk that ends with no fixture is a
    lost sample, not a bias. ``sample_ray`` chooses fixture ``i`` with
    probability ``flux_i / total flux`` and weighs each ray by the total flux.

    .. code-block:: xml

        <emitter type="quadrig" id="rig">
            <emitter type="quadspot" name="front_left">
                <float name="field_angle" value="26"/>
                <rgb name="intensity" value="400"/>
                <transform name="to_world"><lookat origin="-3,-8,6" target="0,0,1"/></transform>
            </emitter>
            <emitter type="quadspot" name="back">
                <string name="profile" value="hard"/>
                <float name="beam_angle" value="30"/>
                <float name="power" value="300"/>
                <transform name="to_world"><lookat origin="0,6,7" target="0,0,0"/></transform>
            </emitter>
        </emitter>
    """

    #: Tells a rig (per-fixture arrays) from a single quadspot: see :func:`is_rig`.
    IS_RIG = True

    def __init__(self, props):
        mi.Emitter.__init__(self, props)  # not super(): the body is shared by per-variant classes
        if not dr.is_jit_v(mi.Float):
            raise ProfileError(f"quadrig needs a JIT variant (llvm_* or cuda_*), not {mi.variant()!r}; "
                               f"in scalar variants use separate quadspot emitters")
        if mi.is_spectral or mi.is_polarized:
            raise ProfileError(f"quadrig supports the RGB and monochrome variants without polarization, not "
                               f"{mi.variant()!r}; in spectral and polarized variants use separate quadspot "
                               f"emitters")
        fixtures, children, textures, table_rows, atlas = [], [], {}, [], None
        for key in props.keys():
            kind = props.type(key)
            if kind == mi.Properties.Type.Object:
                if key == WHEEL_ATLAS:
                    atlas = props.get(key)
                elif key.startswith(TEXTURE_PREFIX):
                    textures[key] = props.get(key)
                else:
                    children.append(key)
            elif key == 'fixtures':
                table_rows = json.loads(props.get(key))
            elif key not in KNOWN_PARAMETERS:
                raise ProfileError(f"quadrig has no parameter '{key}'{did_you_mean(key, KNOWN_PARAMETERS)}; "
                                   f"known parameters: {', '.join(KNOWN_PARAMETERS)} and nested quadspot "
                                   f"fixtures")
        if 'gobo_tiles' in props and atlas is None:
            raise ProfileError(f"quadrig: gobo_tiles = {props.get('gobo_tiles')!r} without a gobo wheel: give its "
                               f"slot images as the texture '{WHEEL_ATLAS}'")
        self.m_wheel = None if atlas is None else GoboWheel(atlas, props.get('gobo_tiles', 1), 'quadrig')
        measured = {}  # (filename, efficacy) -> the table, read once for all the fixtures that use it
        for row in table_rows:
            record = Fixture.from_table_row(row, textures)
            key = (record.filename, record.efficacy)
            if record.profile == 'measured' and key in measured:
                record.measured = measured[key]
            measured[key] = record.check_source(f"quadrig: fixture '{record.name}': ").measured
            fixtures.append(record)
        fixtures += [_child_record(props.get(key), key) for key in children]
        if not fixtures:
            raise ProfileError(f"quadrig '{self.id()}' holds no fixtures; nest at least one "
                               f"<emitter type=\"quadspot\"> in it")
        if len({f.name for f in fixtures}) != len(fixtures):
            raise ProfileError("quadrig: two fixtures have the same name")
        sampler = props.get('sampler', 'auto')
        if sampler not in selection.NAMES:
            raise ProfileError(f"quadrig: sampler = {sampler!r}; choose one of {', '.join(selection.NAMES)}"
                               f"{did_you_mean(sampler, selection.NAMES)}")
        self.m_domain = None  # the scene's box (set_scene_bounds), where the light grid lies
        self.m_sampler_option = sampler
        self._init_arrays(fixtures)
        self.m_flags = mi.EmitterFlags.DeltaPosition
        if self.m_wheel is not None or any(f.texture is not None for f in self.m_families):
            self.m_flags = self.m_flags | mi.EmitterFlags.SpatiallyVarying
        self.m_needs_sample_2 = True
        self.m_needs_sample_3 = False
        self._save()
        self.parameters_changed()

    def _init_arrays(self, fixtures):
        """Per-fixture arrays from the fixtures' records (:class:`.fixture.Fixture`), and the family table."""
        n = len(fixtures)
        self.m_fixture_names = [f.name for f in fixtures]
        self.m_count = n
        keys, self.m_families = {}, []
        kind = np.zeros(n, np.uint32)
        for i, f in enumerate(fixtures):
            key = family_key(f)
            if key not in keys:
                keys[key] = len(self.m_families)
                self.m_families.append(Family(f.profile, key[1], f.measured, f.texture))
            kind[i] = keys[key]
        self.m_kind, self.m_kind_np = mi.UInt32(kind), kind
        self.m_kind_table = table(mi.UInt32(kind))  # what kernels gather (m_kind: per-fixture maths)
        # All fixtures sorted by family, family g at by_family[start[g]:start[g + 1]] (Importance).
        self.m_by_family = table(mi.UInt32(np.argsort(kind, kind='stable')))
        self.m_family_start = table(mi.UInt32(np.concatenate(
            [[0], np.cumsum(np.bincount(kind, minlength=len(self.m_families)))])))
        self.m_fixture_presets = [f.preset for f in fixtures]
        used = [n_ for n_ in ANGLE_PARAMETERS if any(n_ in f.angles for f in fixtures)]
        self.m_angles = {name: mi.Float([f.angles.get(name, 0.0) for f in fixtures]) for name in used}
        channels = dr.size_v(mi.Spectrum)
        colors = np.array([_channels(f.intensity, channels) for f in fixtures], dtype=np.float64)
        self.m_intensity = mi.Spectrum(*[mi.Float(colors[:, k]) for k in range(channels)])
        by_power = np.array([f.power is not None for f in fixtures])
        self.m_by_power, self.m_by_power_np = mi.Bool(by_power), by_power
        self.m_members = [np.nonzero(kind == g)[0] for g in range(len(self.m_families))]
        self.m_power = mi.Float([f.power or 0.0 for f in fixtures]) if by_power.any() else None
        m = np.stack([f.matrix for f in fixtures])  # (n, 4, 4)
        self.m_to_world = mi.AffineTransform4f(mi.Matrix4f(*[mi.Float(m[:, r, c]) for r in range(4)
                                                             for c in range(4)]))
        if self.m_wheel is not None:  # every fixture's wheel in the open position, not turned
            self.m_gobo_slot = mi.Int32(np.full(n, OPEN, np.int32))
            self.m_gobo_rotation = mi.Float(np.zeros(n, np.float32))

    # -- parameters -----------------------------------------------------
    def _arrays(self):
        """The exposed arrays by traverse name."""
        out = dict(self.m_angles)
        out['intensity'] = self.m_intensity
        if self.m_power is not None:
            out['power'] = self.m_power
        out['to_world'] = self.m_to_world
        if self.m_wheel is not None:
            out['gobo_slot'], out['gobo_rotation'] = self.m_gobo_slot, self.m_gobo_rotation
        return out

    def traverse(self, callback):
        for name, value in self._arrays().items():
            callback.put(name, value, mi.ParamFlags.NonDifferentiable if name in WHEEL_KEYS
                         else mi.ParamFlags.Differentiable)

    def _save(self):
        """New references to the current arrays: what a refused update restores."""
        self.m_saved = {name: type(value)(value) for name, value in self._arrays().items()}

    def _read(self, names):
        """The arrays ``names`` (traverse names) as detached NumPy float64: angles (N), intensity
        (channels x N), power (N), to_world (4 x 4 x N)."""
        arrays = self._arrays()
        out = {}
        for name in names:
            value = arrays[name].matrix if name == 'to_world' else arrays[name]
            value = np.array(dr.detach(value), dtype=np.float64)
            out[name] = value.reshape(4, 4, -1) if name == 'to_world' else \
                value.reshape(-1, self.m_count) if name == 'intensity' else value.reshape(-1)
        return out

    def parameters_changed(self, keys=None):
        """Validate and take the new values of the traverse keys ``keys`` (all when None or empty).

        Only what changed is checked and rebuilt (the values are compared with the last accepted
        ones): intensity or power changes refresh the per-fixture weights, the light tree's node
        energies and the cells' distributions; angle changes the profiles (NumPy, uploaded); to_world
        or cone changes the light tree's bounds (a refit) and the light grid. A refused update raises
        ProfileError naming the fixture and the parameter and leaves the rig as it was.
        """
        arrays = self._arrays()
        first = not hasattr(self, 'm_values')
        names = [k for k in (keys or ()) if k in arrays] if keys and not first else list(arrays)
        n = self.m_count
        try:
            for name in names:
                if dr.width(arrays[name]) != n:
                    raise ProfileError(f"quadrig: {name} has {dr.width(arrays[name])} entries; the rig has "
                                       f"{n} fixtures ({', '.join(self.m_fixture_names[:5])}...)")
            values = self._read(names)
            changed = {k for k, v in values.items() if first or not np.array_equal(v, self.m_values[k])}
            check = self._validate({**(self.m_values if not first else {}), **values}, changed)
        except ProfileError:
            for name, value in arrays.items():  # leave the rig as it was
                mi.set_property(value, self.m_saved[name])
            raise
        if first:
            self.m_values = {}
        self.m_values.update(values)
        self.m_check = check
        self._save()
        self._derive(changed, first)

    # -- validation -----------------------------------------------------
    def _validate(self, values, changed):
        """Raise ProfileError naming the fixture and the parameter for any invalid entry (the checks of
        :mod:`.fixture`), checking the entries of ``changed`` (traverse names); ``values``: every
        array as NumPy (:meth:`_read`). Returns → the state of the profile checks (:meth:`_check_angles`)."""
        names = self.m_fixture_names
        angle_names = [k for k in self.m_angles if k in changed]
        if 'intensity' in changed:
            check_intensity(values['intensity'], names)
        by_power = self.m_by_power_np
        power = values.get('power', np.zeros(self.m_count))
        if 'power' in changed:
            check_power(power, by_power, names)
        if 'to_world' in changed:
            check_to_world(values['to_world'], 'quadrig: ', names)
        check_sampling_weight(self.sampling_weight(), f"quadrig '{self.id()}': ")
        angles = {k: values[k] for k in self.m_angles}
        check = self._check_angles(angles) if angle_names or not hasattr(self, 'm_check') else self.m_check
        if angle_names or check['failure'] is not None or {'intensity', 'power'} & changed:
            self._check_emitted(check, values['intensity'], by_power, power)
        if self.m_wheel is not None and (set(WHEEL_KEYS) & changed or angle_names):
            slot = values['gobo_slot']
            # A gobo's uv spans the outer cone (tan of its half angle): narrower than 180 degrees (versine 1).
            wide = None
            if np.any(slot >= 0):
                given = self.m_profile if hasattr(self, 'm_profile') and not angle_names else \
                    self._profile_arrays(angles)
                wide = given['u_given'] >= 1
            check_slots(slot, values['gobo_rotation'], self.m_wheel.tiles, names, wide)
        return check

    def _check_angles(self, angles):
        """Every family's angles: entries of angles a family does not take stay 0, and each distinct
        set of angles passes :func:`profiles.check_parameters` and the single-precision check of its
        versines (:func:`profiles.check_representable`), once: what passed is remembered
        (``m_passed``), so that an update checks only angles not seen before.

        Returns → dict ``groups`` (per family and distinct angles in the order of the fixtures:
        (family, angles, fixture indices, profile)), ``flux`` and ``peak`` per fixture (NaN
        past a failure), ``failure`` (None or (position among the groups, ProfileError)).
        """
        names, n = self.m_fixture_names, self.m_count
        passed = self.__dict__.setdefault('m_passed', {})
        if len(passed) > 1 << 16:
            passed.clear()
        flux, peak = np.full(n, np.nan), np.full(n, np.nan)
        groups, failure = [], None
        for g, fam in enumerate(self.m_families):
            members = self.m_members[g]
            for name, values in angles.items():
                stray = np.nonzero(values[members] != 0)[0] if name not in fam.names else ()
                if len(stray):
                    i = members[stray[0]]
                    failure = (len(groups) - 0.5, ProfileError(
                        f"quadrig: fixture '{names[i]}' ({fam.describe()}) does not take {name}; its entry "
                        f"must stay 0, not {values[i]:g}"))
                    break
            if failure is not None:
                break
            # Fixtures of equal angles are checked once, their intensities together; groups in the
            # order of their first fixture, as the messages name the first.
            if fam.names:
                keys, first, inverse = _unique_rows(np.stack([angles[k][members] for k in fam.names], axis=1))
            else:  # a measured table: one group
                keys, first, inverse = np.zeros((1, 0)), np.zeros(1, np.int64), np.zeros(len(members), np.int64)
            rank = np.argsort(first)
            by_group = np.argsort(inverse, kind='stable')
            bounds = np.concatenate([[0], np.cumsum(np.bincount(inverse, minlength=len(keys)))]).tolist()
            rows = keys.tolist()
            # Each group's flux and peak, set per fixture at once (NaN for groups past a failure).
            values = np.full((len(keys), 2), np.nan)
            for u in rank.tolist():
                key = tuple(rows[u])
                index = members[by_group[bounds[u]:bounds[u + 1]]]
                memo = passed.get((g, key))
                if memo is None:
                    try:
                        memo = self._check_group(fam, key, index)
                    except ProfileError as error:
                        failure = (len(groups), error)
                        break
                    passed[(g, key)] = memo
                groups.append((g, key, index, memo[0]))
                values[u] = memo[1], memo[2]
            flux[members], peak[members] = values[inverse, 0], values[inverse, 1]
            if failure is not None:
                break
        return {'groups': groups, 'flux': flux, 'peak': peak, 'failure': failure}

    def _group_labels(self, fam, index):
        return [f"quadrig: fixture '{self.m_fixture_names[i]}' ({fam.describe()}) " for i in index]

    def _check_group(self, fam, key, index):
        """One distinct set of angles ``key`` of family ``fam`` (fixtures ``index``): the profile's
        parameters and its versines. Returns → (profile, flux, peak)."""
        given = dict(zip(fam.names, key))
        where = f"quadrig: fixture '{self.m_fixture_names[index[0]]}': "
        try:
            if fam.measured is None:
                profiles.check_parameters(fam.profile, **given)
                exact = profiles.make_profile(fam.profile, **given)
                if fam.texture is not None and not exact.cutoff_angle() < 180:
                    raise ProfileError("texture: a projected texture (gobo) needs an outer cone "
                                       "narrower than 180 degrees (set cutoff_angle)")
            else:
                exact = fam.measured
        except ProfileError as error:
            raise ProfileError(f"{where}{error}") from None
        peak = profiles.to_float(exact.intensity_scale)
        flux = check_representable(self._group_labels(fam, index)[0], exact, given, lambda flux: peak, 0.0)
        return exact, flux, peak

    def _check_emitted(self, check, intensity, by_power, power):
        """The axis intensities and the rig's flux within single precision (vectorised over the
        fixtures; an error as :func:`profiles.check_representable` gives it for the first failing
        group), then any failure of :meth:`_check_angles` that comes before."""
        flux, peak = check['flux'], check['peak']
        largest = np.maximum(intensity.max(axis=0), 0.0)
        checked = np.isfinite(flux)
        safe = np.where(checked, flux, 1.0)
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            axis = np.where(by_power, power / safe, peak) * largest
            bad = checked & ~(np.isfinite(axis) & (axis <= FLOAT32_MAX) & (axis * safe <= FLOAT32_MAX))
        failure = check['failure']
        if bad.any():
            at = next(k for k, (_, _, index, _) in enumerate(check['groups']) if bad[index].any())
            if failure is None or at < failure[0]:
                g, key, index, exact = check['groups'][at]
                fam = self.m_families[g]
                labels = self._group_labels(fam, index)
                check_representable(labels[0], exact, dict(zip(fam.names, key)),
                                    lambda f: np.where(by_power[index], power[index] / f, peak[index]),
                                    largest[index], labels, np.where(by_power[index], power[index], np.nan))
        if failure is not None:
            raise failure[1]
        emitted = float(np.sum(np.where(by_power, power / safe, peak) * largest * safe))
        if not emitted <= FLOAT32_MAX:
            raise ProfileError(f"quadrig '{self.id()}': its fixtures emit {emitted:.4g} W in all, beyond single "
                               f"precision (at most {FLOAT32_MAX:.4g} W): every emitted ray of the rig "
                               f"carries the total")

    # -- what the kernels read ------------------------------------------
    def _profile_arrays(self, angles):
        """Per fixture (NumPy, from the angles as stored): ``flux`` (sr), ``peak`` (W/sr per unit
        of intensity at D = 1), ``u_given`` (versine of the outer cone as given), ``u_select`` (the
        same with each cutoff widened across the band of :func:`quadspot.cutoff_band`, what the
        selection evaluates, so that a fixture is chosen wherever its derivative is non-zero too),
        and ``widened`` (the angles with the widened cutoffs)."""
        n = self.m_count
        out = {k: np.zeros(n) for k in ('flux', 'peak', 'u_given', 'u_select')}
        widened = dict(angles)
        if 'cutoff_angle' in angles:
            widened['cutoff_angle'] = angles['cutoff_angle'].copy()
        for g, fam in enumerate(self.m_families):
            members = self.m_members[g]
            if fam.measured is not None:
                prof = fam.measured
                out['u_select'][members] = float(prof.u_end)
            else:
                given = {k: angles[k][members] for k in fam.names}
                prof = profiles.make_profile(fam.profile, check=False, **given)
                out['u_select'][members] = prof.u_end
                if 'cutoff_angle' in fam.names:
                    u_cutoff = profiles.angle_to_u(given['cutoff_angle'])
                    open_ = profiles.make_profile(fam.profile, check=False,
                                                  **{k: v for k, v in given.items() if k != 'cutoff_angle'})
                    band = cutoff_band(open_, u_cutoff)
                    wide = np.where(band > 0, profiles.u_to_angle(u_cutoff + band), given['cutoff_angle'])
                    widened['cutoff_angle'][members] = wide
                    out['u_select'][members] = profiles.make_profile(
                        fam.profile, check=False, **{**given, 'cutoff_angle': wide}).u_end
            out['flux'][members] = prof.flux()
            out['peak'][members] = profiles.to_float(prof.intensity_scale)
            out['u_given'][members] = prof.u_end
        out['widened'] = widened
        return out

    def _derive(self, changed, first=False):
        """Detached per-fixture values, the emission distribution, the light tree and the selection,
        for what ``changed`` (traverse names; all on the first call). NumPy throughout, uploaded as
        opaque tables: an update traces no kernel (but the light grid's, where a cone changed)."""
        n = self.m_count
        values = self.m_values
        arrays = self._arrays()
        for name in changed:
            dr.make_opaque(arrays[name])
        angles_changed = first or any(k in changed for k in self.m_angles)
        if angles_changed:
            angles = {k: values[k] for k in self.m_angles}
            prof = self.m_profile = self._profile_arrays(angles)
            for g, fam in enumerate(self.m_families):
                mask = self.m_kind_np == g
                if first and fam.measured is not None:  # a measured table's Dr.Jit arrays, made before any
                    fam.measured._tables(mi.Float(0.0))  # kernel is traced
                fam.precompute(prof['widened'], mask)
                if 'cutoff_angle' in fam.names:  # the selection's cutoff is widened: the given one apart
                    fam.precompute(angles, mask, 'emit')
                else:
                    fam.built['emit'] = fam.built.get('select')
        prof = self.m_profile
        flux, peak = prof['flux'], prof['peak']
        intensity = values['intensity']
        scale = np.where(self.m_by_power_np, values['power'] / flux, peak) if 'power' in values else peak
        lum_changed = angles_changed or bool({'intensity', 'power'} & changed)
        if lum_changed:
            lum = np.mean(intensity, axis=0) * scale  # tables.luminance: the mean over the channels
            # The selection needs only relative weights: each fixture's luminance over the rig's
            # largest, so that no importance I D cos / r^2 overflows float32 near a bright fixture
            # (an axis intensity of 1e38 W/sr is valid, and its importance at 0.1 m would be inf).
            self.m_relative = lum / lum.max() if lum.max() > 0 else lum
            # Detached copies for importance: choices never carry derivatives (p_i is a constant of
            # the estimator I D / r^2 / p_i, whose expectation is the sum over fixtures).
            self.m_det = {'lum': upload(self.m_relative), 'flux': upload(flux), 'peak': upload(peak)}
            self.m_emission = Power(lum * flux)  # W, in float64 (the total may be large)
            self.m_total_flux = self.m_emission.total
            # The beam table (beam_cones): Y of the axis intensity, and the outer cone as given.
            y = np.array([0.212671, 0.715160, 0.072169]) @ intensity if len(intensity) == 3 else intensity[0]
            self.m_beam_weight = mi.Float(np.asarray(y * scale, np.float32))  # N entries, as the cones
        cones_changed = first or angles_changed or 'to_world' in changed
        if cones_changed:
            m = values['to_world']
            positions = m[:3, 3, :].T
            axes = m[:3, 2, :].T
            axes = axes / np.maximum(np.linalg.norm(axes, axis=1, keepdims=True), 1e-30)
            theta_e = 2 * np.arcsin(np.sqrt(np.clip(0.5 * prof['u_select'], 0, 1)))
            theta_e = np.minimum(theta_e * (1 + CONE_MARGIN[0]) + CONE_MARGIN[1], math.pi)
            self.m_cones = (positions, axes, theta_e)
            u_given = prof['u_given']
            self.m_beams = {'position': positions, 'axis': axes,
                            'cos_cutoff': np.where(u_given >= 2, -1.0, 1.0 - np.minimum(u_given, 2.0))}
        if first or 'to_world' in changed:
            # What the selection loops read per fixture: its position and world-to-local linear map
            # (inverted here once, not per loop step).
            linear = np.transpose(m[:3, :3, :], (2, 0, 1))  # (n, 3, 3)
            to_local = linear_inverse(linear)[0]  # (check_to_world: none is singular)
            self.m_fixture_tables = {
                'position': upload(positions.T, mi.Point3f), 'axis': upload(axes.T, mi.Vector3f),
                'to_local': upload(to_local.transpose(1, 2, 0).reshape(9, n), mi.Matrix3f)}
            # Rotations times a uniform scale keep angles: a rotationally symmetric profile then needs
            # the angle to the world beam axis only (see Importance.falloff).
            gram = np.einsum('nki,nkj->nij', linear, linear)
            scale2 = np.trace(gram, axis1=1, axis2=2)[:, None, None] / 3
            self.m_similar = bool(np.all(np.abs(gram - scale2 * np.eye(3)) <= 1e-5 * scale2))
        tables = {'kind': self.m_kind_table, 'lum': self.m_det['lum'], **self.m_fixture_tables,
                  'by_family': self.m_by_family, 'family_start': self.m_family_start}
        if first:
            self.m_importance = selection.Importance(self.m_families, tables, self.m_similar)
            self.m_tree = LightTree(self.m_importance, *self.m_cones, self.m_relative)
            self._build_selection()
            # The count too, or the exact loops' bound would be a literal of the kernel.
            self.m_count_opaque = dr.opaque(mi.UInt32, n)
            self.m_by_power_table = table(mi.Bool(self.m_by_power))
            dr.make_opaque(self.m_kind, self.m_by_power)
            return
        self.m_importance.tables.update(tables)
        # (The grid's kept weights were evaluated by the same falloff rule: Importance.similar kept.)
        kept_rule = self.m_importance.similar == self.m_similar
        self.m_importance.similar = self.m_similar
        if cones_changed:
            self.m_tree.refit(*self.m_cones, self.m_relative)
            self._build_selection(incremental=kept_rule)
        elif lum_changed:
            self.m_tree.refit(*self.m_cones, self.m_relative, cones=False)
            self.m_grid.reweigh(self.m_relative)

    def set_scene_bounds(self, bbox):
        """Build the light grid over the scene's box (what ``Emitter.set_scene`` does for C++ emitters).

        Parameter ``bbox`` (``mi.ScalarBoundingBox3f`` or None): where lit points
        lie, usually ``scene.bbox()``; :func:`attach_scene` calls this for every
        rig of a scene (Mitsuba 3.9.1 never calls a Python emitter's
        ``set_scene``). Points outside the box (a medium beyond every shape)
        take the light tree, so any box is unbiased; None: the tree everywhere.
        """
        domain = None
        if bbox is not None and bbox.valid():
            lo = np.array([float(bbox.min[k]) for k in range(3)])
            hi = np.array([float(bbox.max[k]) for k in range(3)])
            if np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)):
                domain = (lo, hi)
        self.m_domain = domain
        self._build_selection()

    def _build_selection(self, incremental=False):
        """The strategy ``sampler`` names (``auto``: by size and box) over the tree and, where it
        uses one, the light grid over ``m_domain`` (one place); ``incremental``: the grid over the
        same box updated for the fixtures whose to_world or angles changed (LightGrid.update)."""
        self.m_sampler = selection.resolve(self.m_sampler_option, self.m_count, self.m_domain is not None)
        needs_grid = selection.STRATEGIES[self.m_sampler].needs_box
        # What decides a fixture's cone and its weights in the cells: its to_world and its angles.
        n = self.m_count
        signature = np.concatenate([self.m_values['to_world'][:3].reshape(12, n)] +
                                   [np.reshape(self.m_values[k], (1, n)) for k in self.m_angles]).T
        if not (incremental and self.m_grid.boxed == (needs_grid and self.m_domain is not None)
                and self.m_grid.update(self.m_cones, self.m_relative, signature)):
            self.m_grid = LightGrid(self.m_importance, self.m_cones, self.m_kind_np,
                                    self.m_domain if needs_grid else None, self.m_relative, signature)
        self.m_grid_stats = self.m_grid.stats
        self.m_selection = selection.make(self.m_sampler, self.m_importance, self.m_tree, self.m_grid)

    def strategy(self, name=None):
        """The light-selection strategy (:class:`.selection.Selection`) the rig uses, or (``name``
        given: a name of ``selection.STRATEGIES`` or an alias) another over the rig's tables."""
        if name is None:
            return self.m_selection
        name = selection.resolve(name, self.m_count, self.m_domain is not None)
        grid = self.m_grid
        if selection.STRATEGIES[name].needs_box and not self.m_grid.boxed and self.m_domain is not None:
            grid = LightGrid(self.m_importance, self.m_cones, self.m_kind_np, self.m_domain, self.m_relative)
        return selection.make(name, self.m_importance, self.m_tree, grid)

    # -- evaluation per family ----------------------------------------------
    def _per_family(self, kind, fn, angles, mask=True, index=None):
        """:func:`.tables.per_family` over this rig's families."""
        return per_family(self.m_families, kind, fn, angles, mask, index)

    def _gather_angles(self, source, i, active):
        return {name: dr.gather(mi.Float, v, i, active) for name, v in source.items()}

    def _frame(self, matrix, i, active):
        return mi.AffineTransform4f(dr.gather(mi.Matrix4f, matrix, i, active))

    def _gobo(self, fam, prof, i, d, time, active):
        """Fixture ``i``'s gobos at local direction ``d``: its family's texture times its wheel's slot
        (1 without either)."""
        if fam.texture is None and self.m_wheel is None:
            return 1.0
        uv = gobo_uv(d, prof.cutoff_angle())
        value = 1.0
        if fam.texture is not None:
            si = dr.zeros(mi.SurfaceInteraction3f)
            si.time = time
            si.uv = uv
            value = fam.texture.eval(si, active)
        if self.m_wheel is not None:
            slot = dr.gather(mi.Int32, self.m_gobo_slot, i, active)
            rotation = dr.gather(mi.Float, self.m_gobo_rotation, i, active)
            value = value * self.m_wheel.eval(uv, slot, rotation, time, active)
        return value

    def _flux_of(self, i, angles, active):
        """Flux of fixture ``i``'s distribution (sr), attached when angles are."""
        if any(dr.grad_enabled(v) for v in self.m_angles.values()):
            return self._per_family(dr.gather(mi.UInt32, self.m_kind_table, i, active),
                                    lambda fam, prof, m: mi.Float(prof.flux()), angles, active)
        return dr.gather(mi.Float, self.m_det['flux'], i, active)

    def _axis_intensity(self, i, angles, active):
        """Intensity at ``D = 1`` (Spectrum, W/sr): ``intensity_i`` times the distribution's
        ``intensity_scale``, or times ``power_i / flux_i`` for fixtures set by power."""
        value = dr.gather(mi.Spectrum, self.m_intensity, i, active)
        peak = dr.gather(mi.Float, self.m_det['peak'], i, active)
        if self.m_power is None:
            return value * peak
        by_power = dr.gather(mi.Bool, self.m_by_power_table, i, active)
        power = dr.gather(mi.Float, self.m_power, i, active)
        flux = self._flux_of(i, angles, active)
        return value * dr.select(by_power, power / dr.select(by_power, flux, 1.0), peak)

    def _emitted(self, i, to_point, time, active):
        """Radiant intensity of fixture ``i`` toward world vector ``to_point`` (Spectrum, W/sr), differentiable."""
        frame = self._frame(self.m_to_world.matrix, i, active)
        d = dr.normalize(frame.inverse() @ mi.Vector3f(to_point))
        angles = self._gather_angles(self.m_angles, i, active)
        kind = dr.gather(mi.UInt32, self.m_kind_table, i, active)

        tracked = dr.grad_enabled(angles) or dr.grad_enabled(d)

        def one(fam, prof, lanes):
            falloff = mi.Float(prof.value_direction(d.x, d.y, d.z))
            in_band = False
            if tracked and 'cutoff_angle' in fam.names:  # the step's derivative, as a quadspot's
                u_cutoff = profiles.angle_to_u(dr.select(lanes, angles['cutoff_angle'], SAFE_ANGLES['cutoff_angle']))
                edge, in_band = cutoff_edge(fam.make(angles, lanes, without='cutoff_angle'), u_cutoff,
                                            mi.Float(profiles.versine(d.x, d.y, d.z)))
                falloff = falloff + edge
            return falloff * self._gobo(fam, prof, i, d, time, lanes & ((falloff > 0) | in_band))
        value = self._per_family(kind, one, angles, active, index=None if dr.grad_enabled(angles) else i)
        return dr.select(active, self._axis_intensity(i, angles, active) * value, 0.0)

    # -- choosing a fixture ----------------------------------------------------
    def select_fixture(self, it, sample, active=True):
        """Choose a fixture for reference interaction ``it`` as shadow rays do (the rig's strategy).

        Parameter ``sample`` (Point2f, or a Float in [0, 1) for the first variate: a second one
        is then drawn from the selection's stream seeded by it).
        Returns → (index UInt32, probability Float, valid Bool); :meth:`selection_pdf` gives the
        probabilities (for a ``marginal`` strategy; the resampled one returns its effective one).
        """
        index, pmf = self.m_selection.sample(selection.Point.of(it), _cut_point(sample), mi.Bool(active))
        return index, pmf, pmf > 0

    def selection_pdf(self, it, index, active=True):
        """Probability that :meth:`select_fixture` chooses fixture ``index`` (UInt32) at ``it`` (the strategy's ``pmf``)."""
        return self.m_selection.pmf(selection.Point.of(it), mi.UInt32(index), mi.Bool(active))

    # -- the beam table (BEAMS_PROTOCOL.md) -------------------------------
    def beam_cones(self):
        """Each fixture's cone for the haze integrator: dict of detached arrays of width N.

        ``position`` (Point3f, m), ``axis`` (Vector3f, unit, local +z in world space),
        ``cos_cutoff`` (Float: cosine of the outer cone's half angle, the profile's D = 0 cone or
        its cutoff_angle, whichever is narrower; -1 where it emits over the whole sphere),
        ``weight`` (Float: luminance of the axis radiant intensity, W/sr; a measured table's peak).
        """
        b = self.m_beams
        return {'position': mi.Point3f(*[mi.Float(b['position'][:, k]) for k in range(3)]),
                'axis': mi.Vector3f(*[mi.Float(b['axis'][:, k]) for k in range(3)]),
                'cos_cutoff': mi.Float(b['cos_cutoff']), 'weight': mi.Float(self.m_beam_weight)}

    def fixture_intensity(self, index, p, time=0.0, active=True, wavelengths=None):
        """``(value, to_light, dist)``: the unoccluded ``I_i(w) / r^2`` (Spectrum) fixture ``index``
        (UInt32) sends to world point ``p``, the unit vector from ``p`` to it and the distance:
        ``sample_direction``'s weight times ``ds.pdf`` when it chooses that fixture."""
        i = mi.UInt32(index)
        active = mi.Bool(active) & (i < self.m_count_opaque)
        position = self._frame(self.m_to_world.matrix, i, active).translation()
        to_point = mi.Vector3f(mi.Point3f(p) - position)
        dist = dr.norm(to_point)
        value = self._emitted(i, to_point, mi.Float(time), active) * dr.rcp(dr.squared_norm(to_point))
        return value, -to_point * dr.rcp(dist), dist

    # -- Emitter interface --------------------------------------------------
    def sample_direction(self, it, sample, active=True):
        with dr.suspend_grad():
            i, prob = self.m_selection.sample(selection.Point.of(it), sample, mi.Bool(active))
        valid = prob > 0
        ds = dr.zeros(mi.DirectionSample3f)
        position = self._frame(self.m_to_world.matrix, i, valid).translation()
        ds.p = position
        ds.pdf = prob
        ds.time = it.time
        ds.delta = True
        ds.emitter = mi.EmitterPtr(self)
        ds.uv = mi.Point2f(mi.Float(i), 0.0)  # the fixture's index, for eval_direction
        to_point = mi.Vector3f(it.p - position)
        ds.dist = dr.norm(to_point)
        ds.d = to_point * -dr.rcp(ds.dist)
        value = self._emitted(i, to_point, it.time, valid) * dr.rcp(dr.squared_norm(to_point))
        return ds, dr.select(valid, value / dr.select(valid, prob, 1.0), 0.0)

    def eval_direction(self, it, ds, active=True):
        # The fixture's own position, not ds.p, which differentiable integrators pass detached.
        i = mi.UInt32(ds.uv.x)
        active = mi.Bool(active) & (i < self.m_count_opaque)
        position = self._frame(self.m_to_world.matrix, i, active).translation()
        to_point = mi.Vector3f(it.p - position)
        return self._emitted(i, to_point, it.time, active) * dr.rcp(dr.squared_norm(to_point))

    def sample_ray(self, time, sample1, sample2, sample3, active=True):
        i, pmf, xi = self.m_emission.sample(sample2.x, active)
        angles = self._gather_angles(self.m_angles, i, active)
        kind = dr.gather(mi.UInt32, self.m_kind_table, i, active)

        def one(fam, prof, lanes):
            return tuple(mi.Float(c) for c in prof.sample_direction(xi, sample2.y))
        at = None if dr.grad_enabled(angles) else i
        local = mi.Vector3f(*self._per_family(kind, one, angles, active, index=at))

        def gobo(fam, prof, lanes):
            return mi.Spectrum(self._gobo(fam, prof, i, local, time, lanes)) * mi.Float(prof.flux())
        frame = self._frame(self.m_to_world.matrix, i, active)
        # Sampling proportional to D makes I D / pdf the flux of the fixture for every ray.
        weight = self._axis_intensity(i, angles, active) * self._per_family(kind, gobo, angles, active, index=at)
        ray = mi.Ray3f(frame.translation(), dr.normalize(frame @ local), time, mi.Color0f())
        return ray, dr.select(active & (pmf > 0), weight / dr.select(pmf > 0, pmf, 1.0), 0.0)

    def sample_position(self, time, sample, active=True):
        i, pmf, _ = self.m_emission.sample(sample.x, active)
        frame = self._frame(self.m_to_world.matrix, i, active)
        ps = dr.zeros(mi.PositionSample3f)
        ps.p = frame.translation()
        ps.n = mi.Normal3f(dr.normalize(frame @ mi.Vector3f(0, 0, 1)))
        ps.uv = mi.Point2f(mi.Float(i), 0.0)
        ps.time = time
        ps.pdf = pmf
        ps.delta = True
        return ps, mi.Float(1.0)

    def sample_wavelengths(self, si, sample, active=True):
        return mi.Color0f(), mi.Spectrum(1.0)

    def pdf_wavelengths(self, wavelengths, active=True):
        return mi.Spectrum(1.0)

    def bbox(self):
        m = np.array(dr.detach(self.m_to_world.matrix), dtype=np.float64).reshape(4, 4, -1)
        lo, hi = m[:3, 3, :].min(axis=1), m[:3, 3, :].max(axis=1)
        return mi.ScalarBoundingBox3f(mi.ScalarPoint3f(lo), mi.ScalarPoint3f(hi))

    def fixtures(self):
        """Per-fixture summary for people and EXR headers: list of dicts (name, profile, position, aim)."""
        m = np.array(dr.detach(self.m_to_world.matrix), dtype=np.float64).reshape(4, 4, -1)
        kind = self.m_kind_np
        angles = {k: np.array(dr.detach(v), dtype=np.float64) for k, v in self.m_angles.items()}
        out = []
        for i, name in enumerate(self.m_fixture_names):
            fam = self.m_families[kind[i]]
            axis = m[:3, 2, i] / np.linalg.norm(m[:3, 2, i])
            entry = {'name': name, 'profile': fam.profile, 'position': m[:3, 3, i].tolist(),
                     'direction': axis.tolist()}
            if self.m_fixture_presets[i]:
                entry['fixture'] = self.m_fixture_presets[i]
            entry.update({k: float(angles[k][i]) for k in fam.names})
            out.append(entry)
        return out

    def fixture_names(self):
        """The fixtures' names (XML ``name`` / dict key / table row), in the order of every per-fixture array."""
        return list(self.m_fixture_names)

    def fixture_profiles(self):
        """Each fixture's profile name, in the order of :meth:`fixture_names`."""
        return [self.m_families[k].profile for k in self.m_kind_np]

    def metadata(self):
        """``[(name, info)]``, one per fixture (``<rig id>.<fixture>``): profile, position, direction, angles."""
        rig = self.id() or 'quadrig'
        entries = []
        for f in self.fixtures():
            info = {'type': 'quadrig fixture', 'profile': f['profile']}
            if 'fixture' in f:
                info['fixture'] = f['fixture']
            # The stored float32 values, written back by their shortest decimal (-0.3, not -0.30000001).
            info['position'], info['direction'] = ([float(str(np.float32(v))) for v in f[key]]
                                                   for key in ('position', 'direction'))
            info.update({k: f[k] for k in ANGLE_PARAMETERS if k in f})
            entries.append((f"{rig}.{f['name']}", info))
        return entries

    def to_string(self):
        counts = {}
        for k in self.m_kind_np:
            counts[self.m_families[k].describe()] = counts.get(self.m_families[k].describe(), 0) + 1
        lines = ["QuadRig[", f"  fixtures = {self.m_count},", f"  sampler = {self.m_sampler},",
                 f"  tree depth = {self.m_tree.depth},", f"  flux = {self.m_total_flux:.6g} W,"]
        lines += [f"  {count} x {what}," for what, count in counts.items()]
        lines.append("]")
        return '\n'.join(lines)


def _channels(values, channels):
    """A fixture's intensity (one value or r, g, b) as ``channels`` values (a monochrome variant
    takes the luminance of r, g, b, as a quadspot's ``rgb`` texture does there)."""
    values = list(values)
    if len(values) == channels:
        return values
    if len(values) == 1:
        return values * channels
    return [0.212671 * values[0] + 0.715160 * values[1] + 0.072169 * values[2]] * channels
