"""``power``: a fixture in proportion to its emitted flux, for ``sample_ray`` (light paths start where the power is)."""

import mitsuba as mi
import numpy as np

__all__ = ['Power']


class Power:
    """``p_i = flux_i / total flux`` (a ``mi.DiscreteDistribution``; uniform when the total is 0).

    Parameter ``flux`` (NumPy, N: each fixture's radiant flux, W). The same ``sample``/``pmf``
    pair as the point strategies (:class:`.Selection`), without a point.
    """

    name = 'power'
    marginal = True

    def __init__(self, flux):
        flux = np.asarray(flux, dtype=np.float64)
        self.total = float(flux.sum())
        self.distribution = mi.DiscreteDistribution(mi.Float(flux if self.total > 0 else np.ones(len(flux))))

    def sample(self, sample, active=True):
        """``(index, pmf, reused)``: a fixture for the variate ``sample`` (Float), and the variate
        rescaled to [0, 1) within the fixture's share, for reuse (the direction's sample)."""
        index, reused, pmf = self.distribution.sample_reuse_pmf(sample, active)
        return index, pmf, reused

    def pmf(self, index, active=True):
        return self.distribution.eval_pmf_normalized(index, active)
