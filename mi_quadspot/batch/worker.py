"""What runs in a Dask worker: the scene loaded once per job, looks applied with ``params.update()``, images written atomically.

Each worker process keeps the scene of the job it works on (:data:`_SCENES`,
keyed by :meth:`mi_quadspot.batch.job.Job.key`); a look resets every
parameter the previous look changed to its loaded value, sets its own and
calls ``params.update()`` once, so the compiled kernels are reused (the
angles, intensities and transforms of ``quadspot`` are opaque Dr.Jit
values).  One look renders at a time per process: the scene is shared.
"""

import json
import os
import socket
import threading
import time
import traceback
from pathlib import Path

import numpy as np

from .. import exr, photometry
from ..fit import fit_profiles
from ..scene import (SceneError, check_render_size, default_passes, film_channels, load_scene, one_line_error,
                     render_metadata, render_passes)

from .files import atomic_write
from .job import Look
from .looks import LookError, describe_scene, interpolate, resolve

__all__ = ['prepare_looks', 'render_look', 'fit_file', 'worker_identity']

#: job key -> _LoadedScene; only the latest job is kept (a worker serves one job at a time).
_SCENES = {}
_LOCK = threading.Lock()


class _LoadedScene:
    def __init__(self, settings, threads):
        import drjit as dr
        import mitsuba as mi
        if threads:
            dr.set_thread_count(int(threads))
        dr.set_flag(dr.JitFlag.KernelHistory, True)
        dr.kernel_history()
        resolution = tuple(settings['resolution']) if settings['resolution'] else None
        self.dmx = _dmx_show(settings, resolution) if settings.get('dmx') else None
        self.scene = self.dmx[0].scene if self.dmx else _load(settings, resolution)
        self.params = mi.traverse(self.scene)
        self.description = describe_scene(self.scene, self.params)
        self.touched = set()
        self.hashes = set()   # JIT kernels this process has run for the job (kernel history)
        self.seen_kernels()

    def dmx_values(self, t):
        """The traverse values of the DMX show's frame at ``t`` (s) (:meth:`DMXStage.rig_values`)."""
        stage, show = self.dmx
        return stage.rig_values(stage.values(show.state_at(t), t))

    def seen_kernels(self):
        """The JIT kernels run since the last call (kernel history); their hashes join :attr:`hashes`."""
        import drjit as dr
        jit = [k for k in dr.kernel_history() if k['type'] == dr.KernelType.JIT]
        new = [k for k in jit if k['hash'] not in self.hashes]
        self.hashes.update(k['hash'] for k in jit)
        return jit, new

    def parameter(self, key, value):
        """A traverse value of the loaded type from a NumPy array of :mod:`looks`' layout."""
        import mitsuba as mi
        current = self.params[key]
        kind = self.description.keys[key].kind
        if kind == 'transform':
            return type(current)(mi.Matrix4f(np.asarray(value, dtype=np.float32)))
        if kind == 'scalar':
            return type(current)(value)
        return type(current)(np.asarray(value, dtype=np.int32 if kind == 'index' else np.float32))

    def apply(self, values):
        """Reset what the previous look changed, set ``values`` (key -> array), one ``params.update()``."""
        loaded = self.description.keys
        for key in self.touched - set(values):
            self.params[key] = self.parameter(key, loaded[key].value)
        for key, value in values.items():
            self.params[key] = self.parameter(key, value)
        try:
            self.params.update()
        except Exception:
            self.touched |= set(values)  # a refused look's keys are reset by the next look
            raise
        self.touched = set(values)


def _stage_options(settings, resolution):
    return {'resolution': resolution or (640, 480), 'spp': settings['spp']}


def _load(settings, resolution):
    """The job's scene: a Mitsuba XML file (``load_scene`` sets the variant, registers the emitters,
    loads), or an MVR stage plot, its beams in one quadrig where the variant runs it (``load_stage``)."""
    if not str(settings['scene']).lower().endswith('.mvr'):
        return load_scene(settings['scene'], settings['variant'], settings['defines'], resolution)
    from ..scene import set_variant
    from ..stage import load_stage, read_mvr
    set_variant(settings['variant'])
    return load_stage(read_mvr(settings['scene']), **_stage_options(settings, resolution))


def _dmx_show(settings, resolution):
    """``(DMXStage, show)``: the MVR plot loaded with its gobo wheel (:meth:`DMXStage.load`), its
    beams bound to the job's DMX snapshot or recording."""
    from ..dmx import read_dmx
    from ..dmx.render import DMXStage
    from ..scene import set_variant
    from ..stage import read_mvr
    set_variant(settings['variant'])
    stage = DMXStage.load(read_mvr(settings['scene']), **_stage_options(settings, resolution))
    if not stage.rig:
        raise SceneError(f"variant {settings['variant']!r}: a DMX show renders its beams in one quadrig "
                         f"(a JIT RGB variant such as llvm_ad_rgb)")
    return stage, read_dmx(settings['dmx'])


def _scene(settings, job_key, threads):
    with _LOCK:
        state = _SCENES.get(job_key)
        if state is None:
            _SCENES.clear()
            state = _SCENES[job_key] = _LoadedScene(settings, threads)
        return state


def worker_identity():
    """``'host pid address'`` of this process (the address only inside a Dask worker)."""
    try:
        from distributed import get_worker
        address = get_worker().address
    except (ImportError, ValueError):
        address = ''
    return f'{socket.gethostname()} {os.getpid()} {address}'.strip()


def prepare_looks(settings, job_key, looks, threads=None):
    """Resolve every look of a job against its loaded scene (a task; also warms this worker's cache).

    Parameter ``looks``: :meth:`Look.to_dict` of each look, in job order.
    Returns → ``{"values": {name: {key: array}}, "errors": [message, ...]}``;
    a fade's frames are interpolated between its resolved end looks.
    Scene loading errors come back as one error.
    """
    try:
        state = _scene(settings, job_key, threads)
    except Exception as error:
        return {'values': {}, 'errors': [f"scene '{settings['scene']}': {one_line_error(error)}"]}
    values, errors = {}, []
    try:  # the wavefront of a pass and the film's memory, against this scene's film, before any look
        spp = settings['spp']
        passes = min(settings['passes'] or default_passes(state.scene, spp), spp)
        size = state.scene.sensors()[0].film().crop_size()
        check_render_size(size[0], size[1], -(-spp // passes), film_channels(state.scene),
                          what=f'the film (spp {spp} in {passes} passes)')
    except SceneError as error:
        return {'values': {}, 'errors': [str(error)]}
    with _LOCK:
        state.seen_kernels()  # e.g. the colour matching functions of cct: not a look's
    for entry in looks:
        look = Look(entry['name'], entry['changes'], tuple(entry['fade']) if entry['fade'] else None)
        if entry.get('dmx_t') is not None:
            values[look.name] = state.dmx_values(entry['dmx_t'])
            continue
        if look.fade:
            a, b, t = look.fade
            if a in values and b in values:
                values[look.name] = interpolate(values[a], values[b], t, state.description)
            continue
        try:
            values[look.name] = resolve(look.changes, state.description, look.name)
        except LookError as error:
            errors.append(str(error))
    with _LOCK:
        state.seen_kernels()
    return {'values': values, 'errors': errors}


def render_look(settings, job_key, name, values, outdir, metadata, threads=None, lux=None):
    """Render one look and write ``OUTDIR/<name>.exr`` and ``<name>.png`` (a task).

    Parameter ``values`` (dict): key -> array, from :func:`prepare_looks`.
    Parameter ``metadata`` (dict): header attributes added to those of ``quadspot render``.
    Parameter ``lux`` (dict or None): a look's lux options (:func:`mi_quadspot.lux.grid.lux_options`):
    the illuminance grid of the look too, ``OUTDIR/lux/<name>.json`` and ``.png``.
    Returns → ``{"status": "ok" | "failed", "file", "png", "seconds",
    "worker", "error", "kernels", "kernels_new"}`` (and ``"lux"``): an error while applying
    or rendering the look is returned, not raised, so that the others go on.
    """
    start = time.perf_counter()
    result = {'status': 'failed', 'file': None, 'png': None, 'worker': worker_identity(), 'error': None,
              'kernels': 0, 'kernels_new': 0}
    try:
        state = _scene(settings, job_key, threads)
        with _LOCK:
            state.seen_kernels()  # empties the history: what follows is this look's
            state.apply(values)
            spp = settings['spp']
            passes = settings['passes'] or default_passes(state.scene, spp)
            image, done, _ = render_passes(state.scene, spp, passes)
            jit, new = state.seen_kernels()
            # Kernel history: kernels this process had not run before (for this job) were traced
            # anew, i.e. compiled or fetched from Dr.Jit's disk cache; reused ones are neither.
            result['kernels'] = len(jit)
            result['kernels_new'] = len(new)
            result['kernels_new_sizes'] = sorted(k['operation_count'] for k in new)
            result['kernels_compiled'] = sum(1 for k in jit if not k['cache_hit'])
            render = max(jit, key=lambda k: k['operation_count']) if jit else {}
            result['render_kernel'] = render.get('hash')
            result['render_kernel_ops'] = render.get('operation_count')
            seconds = time.perf_counter() - start
            header = render_metadata(state.scene, settings['scene'], settings['variant'],  # as `quadspot render` ...
                                     settings['defines'], done, spp, passes, seconds, False)
            grid = _lux_grid(state.scene, lux) if lux else None
        header.update(metadata)  # ... and the look: its name and changes
        outdir = Path(outdir)
        exr_path, png_path = outdir / f'{name}.exr', outdir / f'{name}.png'
        atomic_write(exr_path, lambda p: exr.write_exr(p, image, header))
        atomic_write(png_path, lambda p: exr.write_png_preview(p, image))
        if grid is not None:
            result['lux'] = _write_lux(grid, outdir, name)
        result.update(status='ok', file=exr_path.name, png=png_path.name)
    except Exception as error:
        result['error'] = one_line_error(error)
        result['traceback'] = traceback.format_exc(limit=6)
    result['seconds'] = round(time.perf_counter() - start, 4)
    return result


def _lux_grid(scene, options):
    """The look's illuminance grid (:func:`mi_quadspot.lux.lux_grid`) from its checked ``"lux"`` options."""
    from ..lux import lux_grid, parse_plane
    return lux_grid(scene, parse_plane(options['plane']), options['region'], options['grid'],
                    options['normal_toward'], options['indirect'])


def _write_lux(grid, outdir, name):
    """``OUTDIR/lux/<name>.json`` (as ``quadspot lux --json``) and ``.png`` (its heat map), atomically;
    returns the manifest's ``"lux"`` entry: the files and the figures."""
    from ..lux import heat_map
    folder = Path(outdir) / 'lux'
    folder.mkdir(parents=True, exist_ok=True)
    text = json.dumps(grid.to_json(), allow_nan=False)
    atomic_write(folder / f'{name}.json', lambda p: Path(p).write_text(text))
    atomic_write(folder / f'{name}.png', lambda p: heat_map(grid, str(p), title=f'look {name}: illuminance'))
    return {'json': f'lux/{name}.json', 'png': f'lux/{name}.png', **grid.figures()}


def fit_file(path):
    """Fit every fast profile to one photometric file (a task): ``("ok", fit_profiles result)`` or ``("error", message)``."""
    try:
        return 'ok', fit_profiles(photometry.read(path))
    except Exception as error:
        return 'error', one_line_error(error)
