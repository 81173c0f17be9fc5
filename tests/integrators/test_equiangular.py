"""The distance sampler and the cone clipping of quadvolpath, on NumPy (no scene).

References: the equi-angular density of Kulla and Fajardo (2012), eq. 8, against its
normalisation by Gauss-Legendre quadrature written here (tests/references.integrate), a
histogram chi-square of its samples against the quadrature of the density over each bin, and
the cone membership of points along each ray tested one by one (the definition
``(x - p) . a >= cos_cutoff |x - p|``).
"""

import math

import numpy as np
import pytest

from mi_quadspot.integrators import cones, equiangular as ea
from references import chi2_sf, integrate


# (delta, D, t_a, t_b): a light beside the middle of the interval, one far off it, one ahead of
# the interval, a ray passing 2 mm from the light (narrow peak), an interval running to infinity.
CASES = [(5.0, 1.0, 0.0, 10.0), (2.0, 30.0, 0.5, 4.0), (-3.0, 0.4, 0.0, 7.0),
         (4.0, 0.002, 3.0, 5.0), (1.0, 2.0, 0.0, math.inf)]


@pytest.mark.parametrize('delta, D, t_a, t_b', CASES)
def test_pdf_integrates_to_one(delta, D, t_a, t_b):
    """integral of the pdf over [t_a, t_b] = 1 (quadrature; the infinite case on [t_a, 1e7] plus the
    closed-form tail D / (theta span (t - delta)) beyond), and the closed-form integral of 1/r^2 agrees."""
    hi = min(t_b, 1e7)
    kinks = list(delta + D * np.array([-300, -100, -30, -10, -3, -1, 0, 1, 3, 10, 30, 100, 300]))
    kinks += list(delta + np.geomspace(10, 1e7, 60)) if math.isinf(t_b) else []
    pdf = integrate(lambda t: ea.pdf(t, delta, D, t_a, t_b), t_a, hi, kinks=kinks)
    if math.isinf(t_b):
        span = math.pi / 2 - math.atan2(t_a - delta, D)
        pdf += D / (span * (hi - delta))  # the tail: integral of D / (span r^2) ~ D / (span t)
    assert abs(pdf - 1) < 1e-6, pdf
    inv_r2 = integrate(lambda t: 1 / (D * D + (t - delta) ** 2), t_a, hi, kinks=kinks)
    if math.isinf(t_b):
        inv_r2 += 1 / (hi - delta)
    assert abs(ea.integral(delta, D, t_a, t_b) / inv_r2 - 1) < 1e-6


@pytest.mark.parametrize('delta, D, t_a, t_b', CASES)
def test_sampler_matches_pdf(delta, D, t_a, t_b):
    """Chi-square of 200 000 samples in 40 bins of equal probability under the pdf (bin edges from the
    quadrature-checked pdf by bisection), and invert(sample(xi)) = xi."""
    rng = np.random.default_rng(7)
    xi = rng.random(200_000)
    t = ea.sample(xi, delta, D, t_a, t_b)
    assert np.all(np.isfinite(t)) and np.all((t >= t_a) & (t <= t_b))
    finite = t_b if math.isfinite(t_b) else 1e7
    # Bin edges at equal pdf mass, found on a fine grid of the pdf integrated by the trapezoid rule.
    grid = np.unique(np.concatenate([np.linspace(t_a, min(finite, delta + 200 * D + 10), 200_001),
                                     delta + D * np.tan(np.linspace(-1.5707, 1.5707, 20001))]))
    grid = grid[(grid >= t_a) & (grid <= finite)]
    density = ea.pdf(grid, delta, D, t_a, t_b)
    cdf = np.concatenate([[0], np.cumsum(0.5 * (density[1:] + density[:-1]) * np.diff(grid))])
    edges = np.interp(np.linspace(0, cdf[-1], 41)[1:-1], cdf, grid)
    counts = np.bincount(np.searchsorted(edges, t), minlength=40)
    expected = np.full(40, len(t) / 40) * np.diff(np.concatenate([[0], np.interp(edges, grid, cdf), [1]]))
    expected *= len(t) / expected.sum()
    chi2 = float(np.sum((counts - expected) ** 2 / expected))
    assert chi2_sf(chi2, 39) > 1e-4, chi2
    back = ea.invert(t, delta, D, t_a, t_b)
    assert np.max(np.abs(back - xi)) < 1e-6


def test_cone_clip_against_membership():
    """The clipped interval of 2000 random rays and cones (half angles 0.5 to 89 degrees) contains
    exactly the points of [0, 20] that are inside the forward cone (4001 points per ray; up to two
    grid points at the ends may differ by the grid's spacing)."""
    rng = np.random.default_rng(1)
    n = 2000
    o = rng.normal(size=(3, n)) * 5
    d = rng.normal(size=(3, n))
    d /= np.linalg.norm(d, axis=0)
    p = rng.normal(size=(3, n)) * 5
    a = rng.normal(size=(3, n))
    a /= np.linalg.norm(a, axis=0)
    c = np.cos(np.radians(rng.uniform(0.5, 89, n)))
    t_a, t_b = cones.clip(o, d, 0.0, 20.0, p, a, c)
    ts = np.linspace(0, 20, 4001)
    wrong = 0
    for i in range(n):
        w = o[:, i:i + 1] + ts * d[:, i:i + 1] - p[:, i:i + 1]
        inside = a[:, i] @ w >= c[i] * np.linalg.norm(w, axis=0)
        wrong += np.sum(inside != ((ts >= t_a[i]) & (ts <= t_b[i]))) > 2
    assert wrong == 0
    # A narrow (1 degree) cone seen along its axis from behind the apex and across it.
    ta, tb = cones.clip([0, 0, -1.0], [0, 0, 1.0], 0.0, 10.0, [0, 0, 0.0], [0, 0, 1.0], math.cos(math.radians(0.5)))
    assert (ta, tb) == (1.0, 10.0)
    ta, tb = cones.clip([-1, 0, 5.0], [1, 0, 0.0], 0.0, 10.0, [0, 0, 0.0], [0, 0, 1.0], math.cos(math.radians(0.5)))
    half = 5 * math.tan(math.radians(0.5))
    assert abs(ta - (1 - half)) < 1e-9 and abs(tb - (1 + half)) < 1e-9
    # Wide cones (90 degrees or more) are not clipped.
    assert cones.clip([0, 0, 0.0], [1, 0, 0.0], 0.0, 3.0, [0, 0, 1.0], [0, 0, 1.0], -0.2) == (0.0, 3.0)
