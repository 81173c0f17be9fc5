"""``power``: a fixture in proportion to its emitted flux, for ``sample_ray`` (light paths start where the power is)."""

import drjit as dr
import mitsuba as mi
import numpy as np

from ..tables import upload

__all__ = ['Power']


class Power:
    """``p_i = flux_i / total flux`` (uniform when the total is 0), sampled by inverting its cdf.

    Parameter ``flux`` (NumPy, N: each fixture's radiant flux, W). The same ``sample``/``pmf``
    pair as the point strategies (:class:`.Selection`), without a point. The pmf and cdf are
    made in NumPy (float64) and uploaded as opaque tables: a rig's update launches no kernel
    for them (``mi.DiscreteDistribution`` normalises on the device).
    """

    name = 'power'
    marginal = True

    def __init__(self, flux):
        flux = np.asarray(flux, dtype=np.float64)
        self.total = float(flux.sum())
        self.count = len(flux)
        pmf = flux / self.total if self.total > 0 else np.full(len(flux), 1.0 / len(flux))
        cdf = np.cumsum(pmf)
        cdf[-1] = 1.0
        self.t = {'pmf': upload(pmf), 'cdf': upload(cdf)}

    def sample(self, sample, active=True):
        """``(index, pmf, reused)``: a fixture for the variate ``sample`` (Float), and the variate
        rescaled to [0, 1) within the fixture's share, for reuse (the direction's sample)."""
        cdf = self.t['cdf']
        # The first entry whose cdf exceeds the sample (a fixture of zero flux is never chosen).
        index = dr.binary_search(0, self.count - 1, lambda i: dr.gather(mi.Float, cdf, i, active) <= sample)
        index = mi.UInt32(index)
        pmf = dr.gather(mi.Float, self.t['pmf'], index, active)
        below = dr.select(index > 0, dr.gather(mi.Float, cdf, index - 1, active & (index > 0)), 0.0)
        reused = dr.clip((sample - below) / dr.select(pmf > 0, pmf, 1.0), 0.0, dr.one_minus_epsilon(mi.Float))
        return index, dr.select(active, pmf, 0.0), reused

    def pmf(self, index, active=True):
        return dr.gather(mi.Float, self.t['pmf'], mi.UInt32(index), active)
