"""``quadvolpath``: a volumetric path tracer that samples scattering distances toward the beams.

Mitsuba's ``volpath`` (and its Python cousin ``prbvolpath``, the model of this loop) picks
scattering distances by free flight, blind to where the beams are. Here, on each medium
segment of a camera or path ray (from a vertex to the next surface or out of the medium):

1. fixtures of the scene's ``quadspot``/``quadrig`` emitters are chosen from a range of the
   beams' table (:class:`.segments.BeamTable`): on a camera ray, the fixtures its cell of the
   image plane can meet (:mod:`.frustum`, lists of up to :data:`.beamtree.LIST_MAX`); elsewhere
   one walk of the beams' light tree to a cluster (:mod:`.beamtree`; the whole table up to 512
   fixtures). In that range each fixture
   has its exact pmf ``P_k`` (which follows its axis ``I / r^2`` integrated over the segment
   clipped to its cone): ``candidates`` of them for each of the ``M = beam_samples`` estimates
   of step 2, stratified (systematic sampling over the running sum of the weights, two passes:
   a fixture of weight share ``s`` gets about ``s M candidates`` of them), and one, ``k'``, for
   step 3;
2. each candidate fixture gets an equi-angular distance (Kulla and Fajardo 2012,
   :mod:`.equiangular`) inside the part of the segment in its cone, from its place in its
   fixture's share of the strata (a fixture's candidates spread evenly over its part of the
   segment); one (fixture, distance) pair is resampled by its unoccluded contribution
   (profile, phase function, transmittance: resampled importance sampling, the weights exact,
   :meth:`QuadVolpath._equiangular`) and its single-scattering estimate
   ``T(t) sigma_s(t) f_p(w, w_k) I_k(w_k) / r^2 T_shadow`` over its resampled density is
   added, divided by ``M`` and weighed by the balance heuristic ``M p_ea / (M p_ea + q)``
   against free flight (its density ``q`` below);
3. free-flight sampling goes on as in ``volpath``; at a real collision ``t`` the beams' next
   event is fixture ``k'`` (probability ``P_k'``), weighed ``q / (M p_ea + q)``: for each
   fixture the two weights sum to one at every ``t``. A segment where a collision could add
   nothing but this (the next vertex beyond ``max_depth``, or no vertex after it and no other
   emitter) has no collisions: it is crossed with weight ``T`` and step 2 alone, weight 1,
   counts the beams on it (:meth:`QuadVolpath._collisions_count`).

``q(t) = sigma_t(t) exp(-majorant (t - t_lo))`` in the channel that free flight samples: the
exact free-flight density in a homogeneous medium; in a heterogeneous one a deterministic
stand-in for it (the density of delta tracking is unknown), which keeps the weights summing
to one at every ``t``, so the sum is unbiased either way. Transmittance is exact in homogeneous
media and estimated by ratio tracking in heterogeneous ones (to the light and, for step 2,
along the segment). Every other emitter (area lights, environment maps, Mitsuba's own lights)
keeps ``volpath``'s treatment: next-event estimation from every vertex, MIS with BSDF and phase
sampling; at medium vertices a next event that picks a beam emitter adds nothing (steps 2 and
3 count the beams there), at surface vertices the beams are sampled as ``volpath`` does.

The image: :meth:`QuadVolpath.render` is Mitsuba's wavefront ``SamplingIntegrator.render`` (the
same samples in the same order: with ``lamp_share = 0`` the same image), except in the pixels
that hold a lamp's image in haze. A point light's glow there grows as ``1 / s`` toward the lamp's
image, so uniform positions over the pixel leave an error with no finite variance, however
exact each ray's estimate; a share ``lamp_share`` of those pixels' samples is drawn around the
lamp's image instead (:mod:`.lamps`) and each of their samples is weighed by the mixture's
density.

Primal only: a derivative (``render_forward``/``render_backward``, i.e. ``dr.backward`` or
``dr.forward`` through ``mi.render(scene, params)``) raises ``NotImplementedError``, naming
``prbvolpath``. JIT variants only, not polarized (a clear error elsewhere).
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np

from . import equiangular, frustum, lamps
from .beamtree import Recent
from .segments import BeamTable, beam_columns

__all__ = ['QuadVolpath', 'BEAM_SAMPLES', 'CANDIDATES', 'LAMP_SHARE']

#: Equi-angular estimates per medium segment (step 2), each with its own candidates from the
#: walk's cluster, weighed ``M p_ea / (M p_ea + q)`` (the balance heuristic with sample counts,
#: Veach 1997, eq. 9.12).
BEAM_SAMPLES = 1
#: Candidates (fixture, distance) resampled per estimate of step 2. bench_haze.py --variants
#: (120 x 90, 8 spp, equal-time RMSE against 8): 300 fixtures 1.16x with 4, 0.88x with 16, 0.89x
#: with 32; 2-5 degree beams (the floor's noise) 0.97x, 1.04x, 1.16x.
CANDIDATES = 16
#: Share of the samples of a pixel that holds a lamp's image drawn around that image
#: (:mod:`.lamps`; the rest uniform over the pixel, as Mitsuba draws them).
LAMP_SHARE = 0.25
#: The slot of a pixel that holds no lamp's image.
_NO_LAMP = 0xFFFFFFFF
#: The lamps' pixels built lately (:meth:`QuadVolpath._lamp_pixels`), by what they depend on.
_LAMP_PIXELS = Recent()


def _channel(spectrum, channel):
    """Component ``channel`` (UInt32) of an RGB ``spectrum``; the first otherwise (spectral, mono)."""
    value = mi.Float(spectrum[0])
    if mi.is_rgb:
        value[channel == 1] = spectrum[1]
        value[channel == 2] = spectrum[2]
    return value


def _balance(pdf_a, pdf_b):
    """The balance heuristic's weight of technique a, 0 where its density is 0."""
    return dr.select(pdf_a > 0, pdf_a / dr.select(pdf_a > 0, pdf_a + pdf_b, 1.0), 0.0)


def _int_property(props, name, default, lowest):
    value = props.get(name, default)
    if not isinstance(value, int) or value < lowest:
        raise ValueError(f"quadvolpath: {name} = {value!r} is not allowed: it must be an integer "
                         f">= {lowest}" + (" (-1: no limit)" if name == 'max_depth' else ""))
    return value


class QuadVolpath:
    """Body of the per-variant class (:func:`mi_quadspot.integrators.plugin_class`): the parameters of ``volpath``."""

    def __init__(self, props):
        type(self).__bases__[0].__init__(self, props)  # not super(): the body is shared by per-variant classes
        if mi.is_polarized or not dr.is_jit_v(mi.Float):
            raise ValueError(f"quadvolpath runs in the JIT variants that are not polarized (llvm_*, cuda_*), "
                             f"not in {mi.variant()!r}; use 'volpath' there")
        max_depth = _int_property(props, 'max_depth', -1, -1)
        self.max_depth = 0xFFFFFFFF if max_depth == -1 else max_depth
        self.rr_depth = _int_property(props, 'rr_depth', 5, 1)
        self.m_hide_emitters = bool(props.get('hide_emitters', False))
        self.m_candidates = _int_property(props, 'candidates', CANDIDATES, 1)
        self.m_beam_samples = _int_property(props, 'beam_samples', BEAM_SAMPLES, 1)
        self.m_lamp_share = props.get('lamp_share', LAMP_SHARE)
        if not isinstance(self.m_lamp_share, (int, float)) or not 0.0 <= self.m_lamp_share < 1.0:
            raise ValueError(f"quadvolpath: lamp_share = {self.m_lamp_share!r} is not allowed: it must be a "
                             f"number in [0, 1) (0: every sample uniform over its pixel, as Mitsuba draws them)")
        self.m_samples_per_pass = _int_property(props, 'samples_per_pass', 0, 0)

    # -- the image: Mitsuba's wavefront render, with positions drawn around the lamps' images ----
    def render(self, scene, sensor=0, seed=0, spp=0, develop=True, evaluate=True):
        """``SamplingIntegrator.render`` of a JIT variant, step for step, except where a pixel
        holds one lamp's image (:func:`.lamps.lamp_pixels`): there the first
        ``max(1, round(lamp_share n))`` samples of each pass of ``n`` are drawn around it
        (:func:`.lamps.square_to_lamp`), and each sample of the pixel is weighed by
        ``1 / p``, ``p`` the mixture's density (1 for a uniform position): the value and alpha
        (unbiased under a box filter, whose weight stays 1), and under a wider filter its weight
        too (the ratio that Mitsuba's splatting already is)."""
        if isinstance(sensor, int):
            sensor = scene.sensors()[sensor]
        film, sampler = sensor.film(), sensor.sampler()
        if spp:
            sampler.set_sample_count(spp)
        spp = sampler.sample_count()
        per_pass = spp if self.m_samples_per_pass == 0 else min(self.m_samples_per_pass, spp)
        if spp % per_pass:
            raise ValueError(f"quadvolpath: sample_count ({spp}) must be a multiple of samples_per_pass ({per_pass})")
        border = film.rfilter().border_size() if film.sample_border() else 0
        size = mi.ScalarVector2u(film.crop_size()) + 2 * border
        film.prepare(self.aov_names())
        wavefront = int(size.x) * int(size.y) * per_pass
        sampler.set_samples_per_wavefront(per_pass)
        sampler.seed(seed, wavefront)
        block = film.create_block()
        block.set_offset(film.crop_offset())
        block.set_coalesce(block.coalesce() and per_pass >= 4)
        idx = dr.arange(mi.UInt32, wavefront)
        pixel = idx // dr.opaque(mi.UInt32, per_pass)
        rank = idx - pixel * per_pass  # the sample's number in its pixel's pass
        origin = mi.ScalarVector2i(film.crop_offset()) - int(border)
        row = pixel // int(size.x)
        pos = mi.Vector2f(mi.Vector2i(pixel - row * int(size.x), row) + origin)
        lamp = self._lamp_pixels(scene, sensor, film, size, origin, per_pass)
        scale = dr.rcp(mi.ScalarVector2f(film.crop_size()))
        offset = -mi.ScalarVector2f(film.crop_offset()) * scale
        medium = sensor.get_medium()
        alpha_film = mi.has_flag(film.flags(), mi.FilmFlags.Alpha)
        with dr.suspend_grad():
            for _ in range(spp // per_pass):
                sample = sampler.next_2d()
                if lamp is not None:
                    slot = dr.gather(mi.UInt32, lamp['slot'], pixel)
                    near = slot != _NO_LAMP
                    c = dr.gather(mi.Point2f, lamp['c'], slot, near) - pos
                    start = slot * (lamps.BINS + 1)
                    drawn = near & (rank < lamp['count'])
                    around, pdf_around = lamps.square_to_lamp(sample, c, lamp['cdf'], start, drawn)
                    local = dr.select(drawn, around, sample)
                    pdf_around = dr.select(drawn, pdf_around,
                                           lamps.square_to_lamp_pdf(local, c, lamp['cdf'], start, near & ~drawn))
                    share = lamp['count'] / per_pass
                    density = dr.select(near, (1.0 - share) + share * pdf_around, 1.0)
                    sample_pos = pos + local
                    # (a draw whose chord rounded to nothing, on a corner's line, counts 0)
                    weight = dr.select(drawn & (pdf_around <= 0.0), 0.0, dr.rcp(density))
                else:
                    sample_pos, weight = pos + sample, mi.Float(1.0)
                aperture = sampler.next_2d() if sensor.needs_aperture_sample() else mi.Point2f(0.5)
                time = mi.Float(sensor.shutter_open())
                if sensor.shutter_open_time() > 0.0:
                    time += sampler.next_1d() * sensor.shutter_open_time()
                wavelength_sample = sampler.next_1d() if mi.is_spectral else mi.Float(0.0)
                ray, ray_weight = sensor.sample_ray_differential(time, wavelength_sample,
                                                                 dr.fma(sample_pos, scale, offset), aperture)
                if ray.has_differentials:
                    ray.scale_differential(1.0 / math.sqrt(spp))
                L, valid, _ = self.sample(scene, sampler, ray, medium, mi.Bool(True))
                value = mi.unpolarized_spectrum(ray_weight * L) * weight
                alpha = dr.select(valid, weight, 0.0)
                filter_weight = mi.Float(1.0) if lamp is None or self._box(film) else weight
                if mi.has_flag(film.flags(), mi.FilmFlags.Special):
                    block.put(sample_pos, film.prepare_sample(value, ray.wavelengths, block.channel_count(),
                                                              filter_weight, alpha, valid))
                else:
                    block.put(sample_pos, ray.wavelengths, value, alpha if alpha_film else 1.0, filter_weight)
                if spp // per_pass > 1:
                    sampler.advance()
                    sampler.schedule_state()
                    dr.eval(block.tensor())
            film.put_block(block)
            result = None
            if develop:
                result = film.develop()
                dr.schedule(result)
            else:
                film.schedule_storage()
            if evaluate:
                dr.eval()
        return result

    @staticmethod
    def _box(film):
        return film.rfilter().radius() <= 0.5 and not film.sample_border()

    def _lamp_pixels(self, scene, sensor, film, size, origin, per_pass):
        """The lamps' pixels (:mod:`.lamps`) as kernel inputs: ``slot`` per pixel
        (:data:`_NO_LAMP`: none), each slot's lamp image ``c`` (raster) and angular table ``cdf``
        (running sums, slot-major), and ``count``, the samples of a pass drawn around it; None
        where no sample is (``lamp_share`` 0, one sample a pass, no medium, no beam emitter, a
        sensor other than a pinhole)."""
        if self.m_lamp_share == 0.0 or per_pass < 2 or not self._has_media(scene, sensor.get_medium()):
            return None
        view = frustum.camera_view(sensor)
        if view is None:
            return None  # not a pinhole: a lamp's image is no point (thin lens), or no image (meters)
        column = beam_columns(scene)
        if len(column['weight']) == 0:
            return None
        position, axis, cos_cutoff, weight = (column[key] for key in ('position', 'axis', 'cos_cutoff', 'weight'))

        def build():
            pixel, lamp, c = lamps.lamp_pixels(sensor, position, size, origin)
            cdf = lamps.angular_pmf(sensor, c, position[lamp], axis[lamp], cos_cutoff[lamp], weight[lamp],
                                    film.crop_offset(), film.crop_size())
            slot = np.full(int(size.x) * int(size.y), _NO_LAMP, dtype=np.uint32)
            slot[pixel] = np.arange(len(pixel), dtype=np.uint32)
            # Two slots at least, none in view included: a moved camera renders with the same kernel.
            return (slot, np.concatenate([c, np.zeros((2, 2))]),
                    np.concatenate([cdf, lamps.running_sum(np.ones((2, lamps.BINS)))]))
        key = [position, axis, cos_cutoff, weight, view['origin'], view['frame'], view['extent'], list(size),
               list(origin), list(film.crop_offset()), list(film.crop_size())]
        slot, c, cdf = _LAMP_PIXELS.get(key, build)
        out = {'slot': mi.UInt32(slot), 'c': mi.Point2f(c[:, 0], c[:, 1]), 'cdf': mi.Float(cdf.ravel())}
        for value in out.values():
            dr.make_opaque(value)
        # Fixed counts per pixel (Veach 1997, eq. 9.12): at least one.
        out['count'] = max(1, round(self.m_lamp_share * per_pass))
        return out

    # -- derivatives: not offered ------------------------------------------------
    def render_forward(self, *args, **kwargs):
        raise NotImplementedError(
            'quadvolpath renders the primal image only: it has no derivatives (forward mode). '
            "Differentiate with 'prbvolpath' (same parameters).")

    def render_backward(self, *args, **kwargs):
        raise NotImplementedError(
            'quadvolpath renders the primal image only: it has no derivatives (backward mode). '
            "Differentiate with 'prbvolpath' (same parameters).")

    def to_string(self):
        return f'QuadVolpath[max_depth = {self.max_depth}, rr_depth = {self.rr_depth}]'

    # -- the scene ------------------------------------------------------------------
    @staticmethod
    def _has_media(scene, medium):
        if medium is not None:
            return True
        # (the sensor's medium arrives as ``medium``: Python sees no Sensor.medium())
        return any(s.interior_medium() is not None or s.exterior_medium() is not None for s in scene.shapes())

    @staticmethod
    def _homogeneous_only(scene, medium):
        media = [medium] if medium is not None else []
        for s in scene.shapes():
            media += [m for m in (s.interior_medium(), s.exterior_medium()) if m is not None]
        return all(m.is_homogeneous() for m in media)

    def sample(self, scene, sampler, ray, medium=None, active=True):
        with dr.suspend_grad():
            table = BeamTable(scene) if self._has_media(scene, medium) else None
            beams = table is not None and table.count > 0
            self.m_null = not self._homogeneous_only(scene, medium)
            L, valid = self._sample(scene, sampler, ray, medium, active, table, beams)
        return L, valid, []

    # -- transmittance ----------------------------------------------------------------
    @dr.syntax
    def _transmittance(self, scene, sampler, ray, medium, channel, active, surfaces=True, tail=0.0):
        """Transmittance along ``ray`` up to ``ray.maxt`` starting in ``medium``: exact in homogeneous
        media, ratio tracking in heterogeneous ones, null surfaces crossed (medium changes followed),
        0 at an opaque one. ``surfaces=False``: the ray is known to cross no surface (a piece of a
        segment), no intersection is traced; the last ``tail`` of the ray is searched for no surface
        (it is in the medium all the same)."""
        ray = mi.Ray3f(ray)
        active = mi.Bool(active)
        medium = dr.select(active, medium, dr.zeros(mi.MediumPtr))
        max_dist = mi.Float(ray.maxt)
        total_dist = mi.Float(0.0)
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.t = mi.Float(dr.inf)
        needs_intersection = mi.Bool(surfaces)
        transmittance = mi.Spectrum(1.0)
        while active:
            remaining = max_dist - total_dist
            active &= remaining > 0.0
            if dr.hint(surfaces, mode='scalar'):
                needs_intersection &= active
                ray.maxt = remaining - tail
                si[needs_intersection] = scene.ray_intersect(ray, needs_intersection)
                needs_intersection &= False
            ray.maxt = remaining
            in_medium = active & (medium != None)
            on_surface = active & ~in_medium
            mei = medium.sample_interaction(ray, sampler.next_1d(in_medium), channel, in_medium)
            mei.t[in_medium & (si.t < mei.t)] = dr.inf
            factor = mi.Spectrum(1.0)
            # Homogeneous: straight to the next surface or the end (exact exponential).
            homogeneous = in_medium & medium.is_homogeneous()
            mei.t[homogeneous] = dr.minimum(remaining, si.t)
            factor[homogeneous] = medium.transmittance_eval_pdf(mei, si, homogeneous)[0]
            mei.t[homogeneous] = dr.inf
            escaped = in_medium & ~mei.is_valid()
            # Ratio tracking: each tentative collision multiplies by sigma_n / majorant.
            collided = in_medium & mei.is_valid()
            ray.o[collided] = mei.p
            si.t[collided] = si.t - mei.t
            factor[collided] *= mei.sigma_n / mei.combined_extinction
            on_surface |= escaped
            on_surface &= si.is_valid() & ~collided
            bsdf = si.bsdf(ray)
            factor[on_surface] *= bsdf.eval_null_transmission(si, on_surface)
            transmittance *= factor
            ray[on_surface] = si.spawn_ray(mi.Vector3f(ray.d))
            needs_intersection |= on_surface
            active &= (collided | on_surface) & dr.any(transmittance != 0.0)
            total_dist[active] += dr.select(collided, mei.t, si.t)
            transition = on_surface & si.is_medium_transition()
            medium[transition] = si.target_medium(ray.d)
        return transmittance

    def _collisions_count(self, depth, others):
        """Whether a collision on a segment that starts at ``depth`` (UInt32) can add more than the
        beams' single scattering there, which step 2 alone estimates (its MIS weight then 1): a
        vertex at ``depth + 1`` is kept (``depth + 1 < max_depth``) and it has another emitter
        to sample or to hit (``others``, Python bool) or a further vertex to scatter from
        (``depth + 2 < max_depth``). Where not, free flight would only decide at random whether
        the segment's end is reached (with probability T, weight 1): crossing it with weight T
        instead keeps the surface behind the haze (a lit floor) free of that coin's noise."""
        kept = depth + 1 < self.max_depth
        return kept & ((depth + 2 < self.max_depth) | others)

    def _free_flight_density(self, medium, mei, t, t_lo, channel, active):
        """``q(t) = sigma_t(t) exp(-majorant (t - t_lo))`` in the sampled channel (module docstring),
        from the coefficients that ``mei`` carries (:meth:`_medium_interaction`)."""
        q = _channel(mei.sigma_t, channel) * dr.exp(-_channel(mei.combined_extinction, channel) *
                                                    dr.maximum(t - t_lo, 0.0))
        return dr.select(active, q, 0.0)

    def _to_fixture(self, scene, sampler, mei, to_light, dist, medium, channel, active):
        """Transmittance from ``mei`` to a fixture at ``dist`` along ``to_light``: surfaces searched up
        to ``1 - ShadowEpsilon`` of the way (the fixture's own housing is not its shadow), the medium
        the whole way (shortened, it was ``exp(sigma_t dist ShadowEpsilon)`` too bright, 4e-4 in the
        quadrature test)."""
        shadow = mei.spawn_ray(to_light)
        shadow.maxt = dist
        return self._transmittance(scene, sampler, shadow, medium, channel, active,
                                   tail=dist * mi.math.ShadowEpsilon)

    def _beam_event(self, scene, sampler, table, medium, mei, k, pmf, channel, active):
        """``f_p I_k / r^2 T_shadow / P_k`` at the medium interaction ``mei`` for fixture ``k``."""
        value, to_light, dist = table.intensity(k, mei.p, mei.time, mei.wavelengths, active)
        active &= dr.any(value != 0.0) & (pmf > 0)
        tr = self._to_fixture(scene, sampler, mei, to_light, dist, medium, channel, active)
        phase_val, _ = mei.medium.phase_function().eval_pdf(mi.PhaseFunctionContext(sampler), mei, to_light, active)
        return dr.select(active, phase_val * value * tr / dr.select(active, pmf, 1.0), 0.0)

    def _medium_interaction(self, medium, seg_o, seg_d, t, time, wavelengths, active, fixed=None):
        """The medium interaction at ``seg_o + t seg_d`` (for phase function and coefficients);
        ``fixed``: the coefficients ``(sigma_s, sigma_n, sigma_t, majorant)`` of a homogeneous
        medium, found once per segment (:meth:`_coefficients`), not asked of the medium again."""
        mei = dr.zeros(mi.MediumInteraction3f)
        mei.t = t
        mei.p = seg_o + t * seg_d
        mei.wi = -seg_d
        mei.sh_frame = mi.Frame3f(mei.wi)
        mei.time = time
        mei.wavelengths = wavelengths
        mei.medium = medium
        mei.mint = 0.0
        if fixed is None:
            sigma_s, sigma_n, sigma_t = medium.get_scattering_coefficients(mei, active)
            majorant = medium.get_majorant(mei, active)
        else:
            sigma_s, sigma_n, sigma_t, majorant = fixed
        mei.sigma_s, mei.sigma_n, mei.sigma_t = sigma_s, sigma_n, sigma_t
        mei.combined_extinction = majorant
        return mei

    def _coefficients(self, medium, ray, active):
        """``(sigma_s, sigma_n, sigma_t, majorant)`` of the segment's medium where every medium of the
        scene is homogeneous (the same at every point: two medium calls per segment, not two per
        candidate), else None."""
        if self.m_null:
            return None
        mei = self._medium_interaction(medium, ray.o, ray.d, mi.Float(0.0), ray.time, ray.wavelengths, active)
        return mei.sigma_s, mei.sigma_n, mei.sigma_t, mei.combined_extinction

    def _target(self, sampler, table, medium, ray, t, t_lo, k, p_ea, channel, free, active, fixed=None):
        """``g^(t)``, the unoccluded stand-in of the equi-angular integrand (RIS target, step 2):
        ``sigma_s f_p I_k / r^2 exp(-sigma_t (t - t_lo + r)) p_ea / (p_ea + q)``, channel means; positive
        wherever the true integrand is; ``q = 0`` where the segment has no collisions (``~free``).
        Returns (g^, mei, value, to_light, dist, mis)."""
        mei = self._medium_interaction(medium, ray.o, ray.d, t, ray.time, ray.wavelengths, active, fixed)
        value, to_light, dist = table.intensity(k, mei.p, mei.time, mei.wavelengths, active)
        phase_val, _ = mei.medium.phase_function().eval_pdf(mi.PhaseFunctionContext(sampler), mei, to_light, active)
        q = self._free_flight_density(medium, mei, t, t_lo, channel, active & free)
        mis = _balance(self.m_beam_samples * p_ea, q)
        # Along the segment and to the fixture, at the point's extinction (exact when homogeneous).
        attenuation = dr.exp(-dr.mean(mei.sigma_t) * (dr.maximum(t - t_lo, 0.0) + dist))
        g = dr.mean(mei.sigma_s * phase_val * value) * attenuation * mis
        return dr.select(active & dr.isfinite(g), dr.maximum(g, 0.0), 0.0), mei, value, to_light, dist, mis

    @dr.syntax
    def _equiangular(self, scene, sampler, table, medium, ray, t_lo, t_hi, candidates, group, fixed, channel,
                     free, active):
        """Step 2 of the module docstring for the segment ``[t_lo, t_hi]`` of ``ray``.

        ``candidates``: the segment's stratified candidates (:meth:`.BeamTable.select_strata`);
        this estimate takes every ``beam_samples``-th of them from ``group`` on; ``fixed``: the
        segment's medium coefficients (:meth:`_coefficients`). Candidate ``i``
        is fixture ``k_i`` (pmf ``P_k_i``) at the equi-angular distance ``t_i`` of its ``xi_i`` in
        its clipped interval (the candidates of one fixture evenly spread over it); the candidates
        are resampled in proportion to ``g^ / (P_k p_ea)`` (resampled importance sampling, Talbot
        et al. 2005; weighted reservoir with one reused variate), so that the fixture follows its
        profile and phase function at the sampled point, and the distance too, not only its axis
        intensity over the segment; one shadow ray for the chosen pair. The estimate
        ``g(k, t) / g^(k, t) * mean(g^ / (P_k p_ea))`` is unbiased for the sum over the fixtures
        of the integrals of ``g = w_ea f`` whatever ``g^`` (positive where ``g`` is): the mean of
        ``g^ / (P_k p_ea)`` over the stratified candidates is (summed over the groups)."""
        active = mi.Bool(active)
        mine = candidates[group::self.m_beam_samples]
        m = len(mine)
        u_pick = sampler.next_1d(active)
        total = mi.Float(0.0)
        chosen_t = mi.Float(0.0)
        chosen_g = mi.Float(0.0)
        chosen_k = mi.UInt32(0)
        i = mi.UInt32(0)
        while active & (i < m):
            k, pmf, xi = mine[0]
            for n in range(1, m):  # candidate i (unrolled: the candidates are few)
                k = dr.select(i == n, mine[n][0], k)
                pmf = dr.select(i == n, mine[n][1], pmf)
                xi = dr.select(i == n, mine[n][2], xi)
            act = active & (pmf > 0)
            delta, distance, t_a, t_b = table.interval(k, ray.o, ray.d, t_lo, t_hi, act)
            act &= t_b > t_a
            t = equiangular.sample(xi, delta, distance, t_a, t_b)
            p_ea = equiangular.pdf(t, delta, distance, t_a, t_b)
            act &= p_ea > 0
            g = self._target(sampler, table, medium, ray, t, t_lo, k, p_ea, channel, free, act, fixed)[0]
            r = dr.select(act, (g / dr.select(act, p_ea, 1.0)) / dr.select(act, pmf, 1.0), 0.0)
            total += r
            # The reservoir keeps candidate i with probability r / total, the variate reused.
            keep = r > 0
            prob = dr.select(keep, r / dr.select(keep, total, 1.0), 0.0)
            take = keep & (u_pick < prob)
            chosen_t[take] = t
            chosen_g[take] = g
            chosen_k[take] = k
            u_pick = dr.select(take, u_pick / dr.select(take, prob, 1.0),
                               (u_pick - prob) / dr.select(prob < 1, 1.0 - prob, 1.0))
            u_pick = dr.minimum(u_pick, 0.99999994)
            i += 1
        active &= (total > 0) & (chosen_g > 0)
        delta, distance, t_a, t_b = table.interval(chosen_k, ray.o, ray.d, t_lo, t_hi, active)
        p_ea = equiangular.pdf(chosen_t, delta, distance, t_a, t_b)
        _, mei, value, to_light, dist, mis = self._target(sampler, table, medium, ray, chosen_t, t_lo, chosen_k,
                                                          p_ea, channel, free, active, fixed)
        along = mi.Ray3f(ray)
        along.maxt = chosen_t
        tr = self._transmittance(scene, sampler, along, medium, channel, active, surfaces=False)
        tr_shadow = self._to_fixture(scene, sampler, mei, to_light, dist, medium, channel, active)
        phase_val, _ = mei.medium.phase_function().eval_pdf(mi.PhaseFunctionContext(sampler), mei, to_light, active)
        g = tr * mei.sigma_s * phase_val * value * tr_shadow * mis  # the integrand, this fixture's
        # total / g^ first: g^ may be as small as 1e-35 at a soft edge.
        weight = (total / dr.select(active, chosen_g, 1.0)) * (1.0 / m)
        return dr.select(active, g * weight, 0.0)

    # -- next events of the other emitters (volpath's) --------------------------------
    # -- the path ---------------------------------------------------------------------
    @dr.syntax
    def _sample(self, scene, sampler, ray, medium, active, table, beams):
        ray = mi.Ray3f(ray)
        L = mi.Spectrum(0.0)
        throughput = mi.Spectrum(1.0)
        eta = mi.Float(1.0)
        depth = mi.UInt32(0)
        active = mi.Bool(active)
        valid_ray = mi.Bool(False)
        specular_chain = mi.Bool(True)
        medium = dr.zeros(mi.MediumPtr) if medium is None else mi.MediumPtr(medium)
        si = dr.zeros(mi.SurfaceInteraction3f)
        needs_intersection = mi.Bool(True)
        last_scatter_event = dr.zeros(mi.Interaction3f)
        last_scatter_direction_pdf = mi.Float(1.0)
        # The medium segment in flight: origin, direction, limits, distance already tracked.
        seg_ray = dr.zeros(mi.Ray3f)
        seg_lo, seg_hi, seg_offset = mi.Float(0.0), mi.Float(0.0), mi.Float(0.0)
        seg_free = mi.Bool(True)  # free flight samples collisions on this segment (else: crossed, weight T)
        k_ff, pmf_ff = mi.UInt32(0), mi.Float(0.0)
        channel = mi.UInt32(0)
        if dr.hint(mi.is_rgb, mode='scalar'):  # free flight samples one colour channel
            n_channels = dr.size_v(mi.Spectrum)
            channel = mi.UInt32(dr.minimum(n_channels * sampler.next_1d(active), n_channels - 1))
        while active:
            active &= dr.any(throughput != 0.0)
            # Russian roulette.
            q_rr = dr.minimum(dr.max(throughput) * dr.square(eta), 0.99)
            perform_rr = depth > self.rr_depth
            active &= (sampler.next_1d(active) < q_rr) | ~perform_rr
            throughput[perform_rr] = throughput * dr.rcp(q_rr)

            active_medium = active & (medium != None)
            active_surface = active & ~active_medium

            # A new segment: trace to the next surface first (its end).
            intersect = needs_intersection & active
            ray.maxt = dr.inf
            si[intersect] = scene.ray_intersect(ray, intersect)
            needs_intersection &= ~intersect
            new_segment = intersect & active_medium

            if dr.hint(beams, mode='scalar'):
                _, mint, maxt = medium.intersect_aabb(ray)
                seg_ray[new_segment] = mi.Ray3f(ray)
                seg_lo[new_segment] = dr.maximum(mint, 0.0)
                seg_hi[new_segment] = dr.minimum(si.t, maxt)
                seg_offset[new_segment] = 0.0
                seg_free[new_segment] = self._collisions_count(depth, len(scene.emitters()) > len(table.emitters))
                # Only where a scattering vertex still counts (depth + 1 < max_depth): the selection
                # costs a walk of the beams' tree.
                lit = new_segment & (depth + 1 < self.max_depth)
                c = self.m_candidates
                candidates, drawn = table.select_strata(ray.o, ray.d, seg_lo, seg_hi, sampler.next_1d(lit), lit,
                                                        strata=self.m_beam_samples * c, draws=1)
                k_ff[new_segment] = drawn[0][0]
                pmf_ff[new_segment] = dr.select(lit, drawn[0][1], 0.0)
                fixed = self._coefficients(medium, ray, lit)
                for b in range(self.m_beam_samples):  # step 2, M times (unrolled: M is small)
                    L[lit] += throughput * (1.0 / self.m_beam_samples) * self._equiangular(
                        scene, sampler, table, medium, ray, seg_lo, seg_hi, candidates, b, fixed,
                        channel, seg_free, lit)

            # Free flight (delta tracking); a segment without collisions is crossed with weight T.
            ray.maxt[active_medium] = si.t
            crossed = active_medium & ~seg_free
            tracked = active_medium & seg_free
            mei = medium.sample_interaction(ray, sampler.next_1d(tracked), channel, tracked)
            mei.t[tracked & (si.t < mei.t)] = dr.inf
            mei.t[crossed] = dr.inf
            tr, free_flight_pdf = medium.transmittance_eval_pdf(mei, si, tracked)
            tr_pdf = _channel(free_flight_pdf, channel)
            weight = mi.Spectrum(1.0)
            weight[tracked] *= dr.select(tr_pdf > 0.0, tr / tr_pdf, 0.0)
            if dr.hint(beams, mode='scalar'):
                weight[crossed] *= self._transmittance(scene, sampler, ray, medium, channel, crossed, surfaces=False)
            escaped_medium = active_medium & ~mei.is_valid()
            active_medium &= mei.is_valid()
            scatter_prob = mi.Float(1.0)
            act_null = mi.Bool(False)
            if dr.hint(self.m_null, mode='scalar'):
                scatter_prob = dr.mean(mei.sigma_t / mei.combined_extinction)
                act_null = (sampler.next_1d(active_medium) >= scatter_prob) & active_medium
                weight[act_null] *= mei.sigma_n / (1.0 - scatter_prob)
            act_scatter = ~act_null & active_medium
            t_segment = seg_offset + mei.t  # the collision's distance from the segment's origin
            depth[act_scatter] += 1
            last_scatter_event[act_scatter] = mei
            active &= depth < self.max_depth
            act_scatter &= active
            if dr.hint(self.m_null, mode='scalar'):
                ray.o[act_null] = mei.p
                si.t[act_null] = si.t - mei.t
                seg_offset[act_null] = t_segment
            weight[act_scatter] *= mei.sigma_s / scatter_prob
            throughput *= weight

            phase_ctx = mi.PhaseFunctionContext(sampler)
            phase = mei.medium.phase_function()
            phase[~act_scatter] = dr.zeros(mi.PhaseFunctionPtr)

            # The beams' next event at a free-flight collision (step 3), MIS with step 2.
            if dr.hint(beams, mode='scalar'):
                act_b = act_scatter & (pmf_ff > 0)
                delta_b, distance_b, t_a, t_b = table.interval(k_ff, seg_ray.o, seg_ray.d, seg_lo, seg_hi, act_b)
                p_ea = equiangular.pdf(t_segment, delta_b, distance_b, t_a, t_b)
                q = self._free_flight_density(medium, mei, t_segment, seg_lo, channel, act_b)
                mis = _balance(q, self.m_beam_samples * p_ea)
                event = self._beam_event(scene, sampler, table, medium, mei, k_ff, pmf_ff, channel, act_b)
                L[act_b] += throughput * event * mis

            # Surfaces.
            active_surface |= escaped_medium
            # Emitters hit (area lights, environment): volpath's MIS with the last vertex's next event.
            count_direct = ((depth == 0) & active_surface) | specular_chain
            emitter = si.emitter(scene)
            active_e = active_surface & (emitter != None) & ~((depth == 0) & self.m_hide_emitters)
            ds = mi.DirectionSample3f(scene, si, last_scatter_event)
            emitter_pdf = scene.pdf_emitter_direction(last_scatter_event, ds, active_e)
            emitted = emitter.eval(si, active_e)
            mis_hit = _balance(last_scatter_direction_pdf, emitter_pdf)
            L[active_e] += throughput * emitted * dr.select(count_direct, 1.0, mis_hit)

            active_surface &= si.is_valid()
            ctx = mi.BSDFContext()
            bsdf = si.bsdf(ray)

            # Next event from this vertex (surface, or medium for the other emitters).
            act_e_surface = active_surface & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth) & \
                (depth + 1 < self.max_depth)
            specular_chain &= ~act_scatter
            act_e = act_e_surface | act_scatter
            ref = dr.zeros(mi.Interaction3f)
            ref[act_scatter] = mei
            ref[act_e_surface] = si
            emitted, ds = self._emitter_event_at(scene, sampler, table, ref, si, medium, channel,
                                                 act_scatter, act_e_surface, act_e)
            bsdf_val, bsdf_pdf = bsdf.eval_pdf(ctx, si, si.to_local(ds.d), act_e_surface)
            phase_val, phase_pdf = phase.eval_pdf(phase_ctx, mei, ds.d, act_scatter)
            nee_weight = dr.select(act_e_surface, bsdf_val, phase_val)
            nee_pdf = dr.select(ds.delta, 0.0, dr.select(act_e_surface, bsdf_pdf, phase_pdf))
            L[act_e] += throughput * nee_weight * emitted * _balance(ds.pdf, nee_pdf)

            # Phase function sampling.
            valid_ray |= act_scatter
            wo, phase_weight, phase_pdf = phase.sample(phase_ctx, mei, sampler.next_1d(act_scatter),
                                                       sampler.next_2d(act_scatter), act_scatter)
            act_scatter &= phase_pdf > 0.0
            throughput[act_scatter] *= phase_weight
            ray[act_scatter] = mei.spawn_ray(wo)
            needs_intersection |= act_scatter
            last_scatter_direction_pdf[act_scatter] = phase_pdf

            # BSDF sampling.
            bs, bsdf_weight = bsdf.sample(ctx, si, sampler.next_1d(active_surface),
                                          sampler.next_2d(active_surface), active_surface)
            active_surface &= bs.pdf > 0
            throughput[active_surface] *= bsdf_weight
            eta[active_surface] *= bs.eta
            ray[active_surface] = si.spawn_ray(si.to_world(bs.wo))
            needs_intersection |= active_surface
            non_null = active_surface & ~mi.has_flag(bs.sampled_type, mi.BSDFFlags.Null)
            depth[non_null] += 1
            last_scatter_event[non_null] = si
            last_scatter_direction_pdf[non_null] = bs.pdf
            valid_ray |= non_null
            specular_chain |= non_null & mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
            specular_chain &= ~(active_surface & mi.has_flag(bs.sampled_type, mi.BSDFFlags.Smooth))
            transition = active_surface & si.is_medium_transition()
            medium[transition] = si.target_medium(ray.d)
            active &= active_surface | active_medium
        return L, valid_ray

    def _emitter_event_at(self, scene, sampler, table, ref, si, medium, channel, at_medium, at_surface, active):
        """One emitter chosen as Mitsuba's scene does, ``(emitted * transmittance, ds)``; at medium
        vertices (``at_medium``) a beam emitter adds nothing (the beam estimates count it). The shadow
        ray starts in the medium on the side of the sampled direction at a surface with media."""
        index, weight, u = scene.sample_emitter(sampler.next_1d(active), active)
        emitter = dr.gather(mi.EmitterPtr, scene.emitters_dr(), index, active)
        if table is not None:
            beam = mi.Bool(False)
            for e in table.emitters:
                beam |= emitter == mi.EmitterPtr(e)
            active &= ~(at_medium & beam)
        ds, value = emitter.sample_direction(ref, mi.Point2f(u, sampler.next_1d(active)), active)
        ds.pdf *= scene.pdf_emitter(index, active)
        value *= weight
        active &= ds.pdf != 0.0
        start = dr.select(active, medium, dr.zeros(mi.MediumPtr))
        start[at_surface & si.is_medium_transition()] = si.target_medium(ds.d)
        shadow = ref.spawn_ray_to(ds.p)
        tr = self._transmittance(scene, sampler, shadow, start, channel, active)
        return dr.select(active, value * tr, 0.0), ds
