"""Derivatives of renders of ``quadspot`` by its parameters: forward mode, backward mode and finite differences agree.

Reference: central finite differences of primal renders, with the same
sampler seed as the derivative pass (a delta light lit by ``prb``, ``path``
or ``direct_projective`` then has the same camera samples in every render,
so the difference quotient has no Monte Carlo noise), summed in float64.
The functional is the mean of the image weighted by a fixed image (a ramp,
a bump and noise), so every pixel counts. Every profile and way to set it
(CONFIGS), every exposed parameter (angles, cutoff_angle, intensity.value or
power, to_world by a translation and by a rotation) and all three
integrators (the paths that move a cutoff's step: every profile with
``path``, one with each integrator, see EDGE_EVERY_INTEGRATOR); within 1%.

Also: ``params.update()`` reaches the next render without a new kernel
(Dr.Jit's kernel history), successive to_world updates reach the emitter,
invalid updates raise ``ProfileError``; and the one known gap, kept visible
as a strict xfail: prb/direct_projective miss part of d/d(light position).

Run as a script (``python tests/test_gradients.py [config ...]``) to print
the table of all derivatives.
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest


RES = 48


SPP = 16


#: A cutoff cone puts a step into the image, and the hard and linear profiles a kink (a jump in
#: slope) where they reach 0: there the difference quotient and the derivative of each camera
#: sample differ (by the share of samples the edge crosses), and agree to 1% only in the mean
#: over more samples.
RES_EDGE = 256  # across a cutoff's step


RES_KINK = 192  # across a kink


SPP_EDGE = 64


KINKED = ('hard', 'linear')


TOL = 0.01  # relative disagreement allowed (the issue: 1%)


LIGHT_TO_WORLD = dict(origin=[0.3, 0.2, 2.5], target=[-0.2, 0.1, 0.0], up=[0, 1, 0])


#: Emitter settings covering every profile and every way to set it.
CONFIGS = {
    'soft_field': dict(profile='soft', field_angle=40.0),
    'soft_beam_cutoff': dict(profile='soft', beam_angle=28.0, cutoff_angle=44.0),
    'hard_field_cutoff': dict(profile='hard', field_angle=40.0, cutoff_angle=40.7),
    'hard_beam_power': dict(profile='hard', beam_angle=30.0, power=20.0),
    'warn_field': dict(profile='warn', field_angle=40.0),
    'warn_beam_cutoff': dict(profile='warn', beam_angle=24.0, cutoff_angle=44.0),
    'warn_exponent': dict(profile='warn', exponent=30.0),
    'linear': dict(profile='linear', beam_angle=30.0, field_angle=40.0, cutoff_angle=41.5),
    'smoothstep': dict(profile='smoothstep', beam_angle=34.0, field_angle=40.0),
    'smoothstep_power': dict(profile='smoothstep', beam_angle=34.0, field_angle=40.0, power=20.0),
    'dual': dict(profile='dual', beam_angle=22.0, field_angle=40.0),
}


INTEGRATORS = ('prb', 'path', 'direct_projective')


#: Finite-difference steps: degrees for angles and rotations, relative for intensity/power,
#: world units for translations. Small, as the hard and linear profiles have kinks (their
#: difference quotients err by O(h) where a kink crosses a camera sample)...
STEPS = {'angle': 0.05, 'scale': 0.01, 'translate': 0.005, 'rotate': 0.05}


#: ...but wider across a cutoff's step, where a difference quotient averages over a band of width h.
STEPS_EDGE = {'angle': 0.2, 'scale': 0.01, 'translate': 0.03, 'rotate': 0.2}


#: Integrators that miss the derivative by the light's position of the cosine at the lit point:
#: they sample the light with derivatives suspended and rebuild the direction from a detached
#: ``ds.p`` (Mitsuba 3.9.1 prb.py, direct_projective.py); the emitter's own part reaches them.
POSITION_BLIND = ('prb', 'direct_projective')


def make_scene(emitter, integrator='prb', res=RES, spp=SPP):
    """A diffuse plane seen from above, lit obliquely by ``emitter`` (a quadspot dict) with id ``light``."""
    integrator_dict = {'type': integrator, 'max_depth': 3}
    return mi.load_dict({
        'type': 'scene',
        'integrator': integrator_dict,
        'sensor': {'type': 'perspective', 'fov': 60,
                   'to_world': mi.ScalarTransform4f().look_at(origin=[0, 0, 4], target=[0, 0, 0], up=[0, 1, 0]),
                   'film': {'type': 'hdrfilm', 'width': res, 'height': res, 'rfilter': {'type': 'box'}},
                   'sampler': {'type': 'stratified', 'sample_count': spp}},
        'plane': {'type': 'rectangle', 'to_world': mi.ScalarTransform4f().scale(3),
                  'bsdf': {'type': 'diffuse', 'reflectance': {'type': 'rgb', 'value': 0.6}}},
        'light': emitter,
    })


def emitter_dict(config):
    """The quadspot dict of a CONFIGS entry (intensity an ``rgb`` unless power is set)."""
    d = {'type': 'quadspot', 'to_world': mi.ScalarTransform4f().look_at(**LIGHT_TO_WORLD)}
    d.update(config)
    if 'power' not in config:
        d['intensity'] = {'type': 'rgb', 'value': [4.0, 3.0, 2.0]}
    return d


def parameters_of(config):
    """Names of the one-dimensional parameter paths to check for a config: (name, kind)."""
    names = [(k, 'angle') for k in ('beam_angle', 'field_angle', 'exponent', 'cutoff_angle') if k in config]
    names.append(('power', 'scale') if 'power' in config else ('intensity.value', 'scale'))
    names += [('to_world.translate', 'translate'), ('to_world.rotate', 'rotate')]
    return names


def _rotation(axis, angle_deg):
    """Rotation matrix (mi.Matrix4f) by ``angle_deg`` (Dr.Jit Float) about a unit ``axis``, Rodrigues' formula."""
    a = dr.deg2rad(angle_deg)
    c, s = dr.cos(a), dr.sin(a)
    x, y, z = axis
    C = 1 - c
    return mi.Matrix4f(c + x * x * C, x * y * C - z * s, x * z * C + y * s, 0,
                       y * x * C + z * s, c + y * y * C, y * z * C - x * s, 0,
                       z * x * C - y * s, z * y * C + x * s, c + z * z * C, 0,
                       0, 0, 0, 1)


def weight_image(res):
    """Fixed weights: a ramp across the image (so that moving the beam changes the functional) plus noise."""
    y, x = np.mgrid[-1:1:res * 1j, -1:1:res * 1j]
    noise = np.random.default_rng(5).uniform(-0.2, 0.2, (res, res, 3))
    bump = 1.5 * np.exp(-(x * x + y * y) / 0.15)  # so that narrowing the beam at a fixed power counts
    return ((1 + 0.6 * x + 0.3 * y + bump)[..., None] + noise).astype(np.float32)


class Probe:
    """Sets the scene parameters of a config from one scalar offset ``t`` per parameter path."""

    def __init__(self, scene, config, res):
        self.params = mi.traverse(scene)
        self.config = config
        self.paths = parameters_of(config)
        self.base = {}
        for name, _ in self.paths:
            key = 'light.' + name.split('.')[0] if name.startswith('to_world') else 'light.' + name
            self.base.setdefault(key, type(self.params[key])(self.params[key]))
        self.weight_np = weight_image(res).astype(np.float64)
        self.weight = mi.TensorXf(self.weight_np)

    def set(self, offsets):
        """Write base values moved by ``offsets`` (name -> Float or float) and update the scene."""
        p = self.params
        t = {name: offsets.get(name, 0.0) for name, _ in self.paths}
        for name, kind in self.paths:
            if kind == 'angle':
                p['light.' + name] = mi.Float(self.base['light.' + name]) + t[name]
            elif kind == 'scale':
                p['light.' + name] = self.base['light.' + name] * (1 + t[name])
        # to_world = translate(t e) @ T0 @ rotate(axis, t degrees)
        T0 = self.base['light.to_world']
        e = [0.6, 0.8, 0.0]
        shift = mi.Matrix4f(1, 0, 0, e[0] * t['to_world.translate'], 0, 1, 0, e[1] * t['to_world.translate'],
                            0, 0, 1, 0, 0, 0, 0, 1)
        axis = [1 / math.sqrt(2), 1 / math.sqrt(2), 0.0]
        p['light.to_world'] = mi.AffineTransform4f(shift @ T0.matrix @ _rotation(axis, mi.Float(t['to_world.rotate'])))
        p.update()

    def functional(self, image):
        """The weighted mean, differentiable (Dr.Jit Float)."""
        return dr.mean((image * self.weight).array)

    def functional_value(self, image):
        """The weighted mean summed in float64, for finite differences."""
        return float(np.mean(np.asarray(image, dtype=np.float64) * self.weight_np))


def derivatives(config_name, integrator, names=None, res=RES, spp=SPP, steps=STEPS, seed=3, seed_grad=11):
    """{parameter path: (forward, backward, central FD)} for one config, integrator and some paths."""
    config = CONFIGS[config_name]
    scene = make_scene(emitter_dict(config), integrator, res, spp)
    probe = Probe(scene, config, res)
    kinds = dict(probe.paths)
    names = names or list(kinds)

    # Backward: one pass for every parameter path.
    t = {n: mi.Float(0.0) for n in names}
    dr.enable_grad(*t.values())
    probe.set(t)
    f = probe.functional(mi.render(scene, probe.params, seed=seed, seed_grad=seed_grad, spp=spp))
    dr.backward(f)
    backward = {n: dr.grad(t[n])[0] for n in names}

    forward = {}
    for n in names:
        t = {n: mi.Float(0.0)}
        dr.enable_grad(t[n])
        probe.set(t)
        f = probe.functional(mi.render(scene, probe.params, seed=seed, seed_grad=seed_grad, spp=spp))
        dr.forward(t[n])
        forward[n] = dr.grad(f)[0]

    fd = {}
    for n in names:
        h = steps[kinds[n]]
        values = []
        for sign in (1, -1):
            probe.set({n: sign * h})
            values.append(probe.functional_value(mi.render(scene, seed=seed_grad, spp=spp)))
        fd[n] = (values[0] - values[1]) / (2 * h)
    probe.set({})
    return {n: (forward[n], backward[n], fd[n]) for n in names}


def disagreement(fwd, bwd, fd):
    """Largest relative difference among the three, relative to the finite difference."""
    scale = abs(fd)
    return max(abs(fwd - fd), abs(bwd - fd), abs(fwd - bwd)) / scale if scale > 0 else math.inf


def edge_paths(config):
    """Paths whose derivative includes the moving step of a cutoff cone (none without a cutoff)."""
    if 'cutoff_angle' not in config:
        return []
    return ['cutoff_angle', 'to_world.translate', 'to_world.rotate']


#: The config whose edge group runs with every integrator; the other configs' edge groups run with
#: ``path`` only. The step's derivative is the emitter's own (the cutoff band of
#: ``quadspot.cutoff_band``, the same code whatever integrator calls it), so one profile per
#: integrator shows that each integrator carries it, and ``path`` checks it for every profile,
#: at a fifth of the suite's time for the whole matrix (the edge renders are 256^2 x 64 spp).
EDGE_EVERY_INTEGRATOR = 'hard_field_cutoff'


def cases():
    """(config, integrator, group, paths): every path of every config, in a smooth and an edge group."""
    out = []
    for config_name, config in CONFIGS.items():
        edge = edge_paths(config)
        smooth = [n for n, _ in parameters_of(config) if n not in edge]
        for integrator in INTEGRATORS:
            for group, names in (('smooth', smooth), ('edge', edge)):
                if group == 'edge' and integrator != 'path' and config_name != EDGE_EVERY_INTEGRATOR:
                    continue
                if integrator in POSITION_BLIND:
                    names = [n for n in names if n != 'to_world.translate']
                if names:
                    out.append((config_name, integrator, group, names))
    return out


def sampling(config_name, group):
    """(res, spp, steps) for a case: more samples across a cutoff's step or a profile's kink."""
    if group == 'edge':
        return RES_EDGE, SPP_EDGE, STEPS_EDGE
    if CONFIGS[config_name]['profile'] in KINKED:
        return RES_KINK, SPP_EDGE, STEPS
    return RES, SPP, STEPS


def _check(config_name, integrator, group, names):
    result = derivatives(config_name, integrator, names, *sampling(config_name, group))
    for name, (fwd, bwd, fd) in result.items():
        err = disagreement(fwd, bwd, fd)
        assert np.isfinite([fwd, bwd, fd]).all() and err < TOL, (
            f'{config_name} ({CONFIGS[config_name]}), {integrator}, d/d {name}: forward {fwd:.6g}, '
            f'backward {bwd:.6g}, FD {fd:.6g}, disagreement {err:.3%}')
    return result


@pytest.mark.parametrize('config_name, integrator, group, names', cases(),
                         ids=[f'{c}-{i}-{g}' for c, i, g, _ in cases()])
def test_forward_backward_fd(variant_llvm, config_name, integrator, group, names):
    """Forward, backward and central FD of a weighted image mean agree within 1% (reference: FD).

    ``edge``: the paths that move a cutoff cone's step, with more camera samples.
    """
    _check(config_name, integrator, group, names)


@pytest.mark.parametrize('integrator', POSITION_BLIND)
@pytest.mark.xfail(strict=True, reason='prb/direct_projective sample delta lights with derivatives '
                   'suspended and rebuild the light direction from a detached position, so the '
                   "derivative of the lit point's cosine by the light's position is lost (Mitsuba 3.9.1)")
def test_position_blind_integrators(variant_llvm, integrator):
    """Known limitation, kept visible: d/d translation with prb/direct_projective differs from FD."""
    _check('soft_field', integrator, 'smooth', ['to_world.translate'])


def _jit_kernels():
    """(hash, cache_hit) of the JIT kernels in Dr.Jit's kernel history since the last call."""
    return [(e['hash'], e['cache_hit']) for e in dr.kernel_history([dr.KernelType.JIT])]


UPDATES = [  # (config, parameter, new value)
    ('linear', 'field_angle', 41.0),
    ('linear', 'beam_angle', 31.0),
    ('linear', 'cutoff_angle', 42.0),
    ('warn_exponent', 'exponent', 25.0),
    ('soft_field', 'intensity.value', [5.0, 1.0, 2.0]),
    ('smoothstep_power', 'power', 30.0),
    ('soft_field', 'to_world', 'shift'),
]


@pytest.mark.parametrize('config_name, name, value', UPDATES, ids=[f'{c}-{n}' for c, n, _ in UPDATES])
def test_update_without_recompiling(variant_llvm, config_name, name, value):
    """After ``params.update()`` the next render changes and compiles no new kernel (Dr.Jit kernel history)."""
    scene = make_scene(emitter_dict(CONFIGS[config_name]), 'prb', 32, 4)
    params = mi.traverse(scene)
    key = 'light.' + name
    assert key in params, f'{key} is not exposed: {list(params.keys())}'
    before = np.array(mi.render(scene, seed=1))  # compiles
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()  # clears it
        again = np.array(mi.render(scene, seed=1))
        first = _jit_kernels()
        if value == 'shift':
            value = mi.AffineTransform4f(mi.ScalarTransform4f().translate([0.3, -0.2, 0.1]).matrix) @ params[key]
        params[key] = value if not isinstance(value, list) else mi.Color3f(value)
        params.update()
        _jit_kernels()  # not counting the update's own evaluation
        after = np.array(mi.render(scene, seed=1))
        second = _jit_kernels()
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert np.array_equal(before, again), 'the same render twice differs'
    change = np.abs(after - before).max()
    assert np.isfinite(after).all() and change > 1e-3 * np.abs(before).max(), (
        f'{key} = {value}: the image did not change (max change {change})')
    assert first and all(hit for _, hit in first), f'render before the update compiled: {first}'
    assert sorted(second) == sorted(first), (
        f'{key} = {value}: the render after params.update() ran kernels {second}, before {first}')


def test_to_world_updates_reach_the_emitter(variant_llvm):
    """Two successive to_world updates equal a scene loaded with the final transform (reference: that scene)."""
    config = CONFIGS['soft_field']
    scene = make_scene(emitter_dict(config), 'prb', 32, 4)
    params = mi.traverse(scene)
    shift = mi.ScalarTransform4f().translate([0.25, 0.0, 0.0])
    for _ in range(2):
        params['light.to_world'] = mi.AffineTransform4f(shift.matrix) @ params['light.to_world']
        params.update()
    moved = np.array(mi.render(scene, seed=1))
    reference = emitter_dict(config)
    reference['to_world'] = mi.ScalarTransform4f().translate([0.5, 0.0, 0.0]) @ reference['to_world']
    expected = np.array(mi.render(make_scene(reference, 'prb', 32, 4), seed=1))
    err = np.abs(moved - expected).max() / np.abs(expected).max()
    assert err < 1e-4, f'two to_world shifts of 0.25 differ from one of 0.5 by {err:.3g} (relative)'


INVALID = [  # (config, parameter, value)
    ('soft_field', 'field_angle', 200.0),
    ('soft_field', 'field_angle', float('nan')),
    ('soft_field', 'field_angle', -5.0),
    ('soft_field', 'field_angle', 0.0),
    ('soft_beam_cutoff', 'cutoff_angle', 30.0),  # narrower than the field angle
    ('linear', 'field_angle', 29.0),  # narrower than the beam angle
    ('linear', 'field_angle', 80.0),  # ramp would start before the axis
    ('warn_exponent', 'exponent', -1.0),
    ('hard_beam_power', 'power', -1.0),
    ('soft_field', 'intensity.value', [-1.0, 1.0, 1.0]),
    ('soft_field', 'intensity.value', [float('nan'), 1.0, 1.0]),
]


@pytest.mark.parametrize('config_name, name, value', INVALID, ids=[f'{c}-{n}-{v}' for c, n, v in INVALID])
def test_invalid_update_raises(variant_llvm, config_name, name, value):
    """An invalid value set through ``params.update()`` raises ProfileError naming the parameter."""
    from mi_quadspot import ProfileError
    scene = make_scene(emitter_dict(CONFIGS[config_name]), 'prb', 16, 1)
    params = mi.traverse(scene)
    params['light.' + name] = mi.Color3f(value) if isinstance(value, list) else value
    with pytest.raises(ProfileError, match=name):
        params.update()


if __name__ == '__main__':
    import sys
    import time
    mi.set_variant('llvm_ad_rgb')
    import mi_quadspot  # noqa: F401  (registers quadspot)
    configs = sys.argv[1:] or list(CONFIGS)
    for name, integrator, group, names in cases():
        if name in configs:
            start = time.time()
            for path, (fwd, bwd, fd) in derivatives(name, integrator, names, *sampling(name, group)).items():
                print(f'{integrator:18s} {name:18s} {path:20s} fwd {fwd:+.6e} bwd {bwd:+.6e} '
                      f'fd {fd:+.6e}  {disagreement(fwd, bwd, fd):.3%}')
            print(f'  ({time.time() - start:.1f} s)', flush=True)
