"""Fitting profiles to measured intensity tables, without rendering: :func:`fit_table` (one profile to
``I(theta)``) and :func:`fit_profiles` (every fast profile to a photometric file, ``quadspot ies``)."""

import math
import time

import numpy as np

from .. import measured, photometry, profiles
from .optimise import ANGLE_UNIT, FitResult, minimize
from .snippets import snippet_angles

__all__ = ['fit_table', 'fit_profiles', 'FAST_PROFILES']

#: The profiles that ``fit_profiles`` fits: every analytic profile of :mod:`profiles`.
FAST_PROFILES = tuple(profiles.PROFILES)


def _table_weights(theta_deg):
    """Solid-angle weights ``sin(theta) dtheta`` of table rows (trapezoid rule over the rows)."""
    theta = np.radians(theta_deg)
    if len(theta) == 1:
        return np.ones(1)
    edges = np.concatenate([[theta[0]], 0.5 * (theta[1:] + theta[:-1]), [theta[-1]]])
    # Exact solid angle of each row's band: 2 pi (cos a - cos b), written with sines for accuracy.
    band = 2 * np.sin(0.5 * (edges[1:] + edges[:-1])) * np.sin(0.5 * (edges[1:] - edges[:-1]))
    return np.maximum(band, 0.0)


def _table_rms(profile_name, angles, u, relative, weights, cutoff_angle=None):
    """Solid-angle weighted RMS of ``D - relative`` (works on NumPy floats and Dr.Jit arrays)."""
    prof = profiles.make_profile(profile_name, check=False, cutoff_angle=cutoff_angle, **angles)
    diff = prof.value(u) - relative
    return diff * diff * weights


def _valid_angles(profile_name, angles, cutoff_angle):
    try:
        profiles.check_parameters(profile_name, cutoff_angle=cutoff_angle, **angles)
        return True
    except profiles.ProfileError:
        return False


def fit_table(theta_deg, intensity, profile, angles=None, cutoff_angle=None, iterations=200,
              lr=0.01, grid=200):
    """Fit a profile's angle(s) to measured intensities ``I(theta)``, without rendering.

    Minimises the solid-angle weighted RMS of ``D(rho) - I(theta) / I(0)``.
    A grid search over the valid angles (robust: the RMS need not be convex)
    gives the start; the engine of :func:`fit_scene` (projected Adam, with
    Dr.Jit derivatives of :mod:`profiles`) refines it.

    Parameter ``theta_deg`` (array): angles from the beam axis in degrees (half
    angles, as photometric tables give them), increasing, starting at 0 (the
    axis value normalises the table; without a 0 row the first row is used).
    Parameter ``intensity`` (array): intensities at those angles (any unit).
    Parameter ``profile`` (str): ``soft``, ``hard``, ``warn``, ``linear`` or ``smoothstep``.
    Parameter ``angles`` (tuple of str): what to fit; default ``field_angle``
    (``soft``/``hard``/``warn``) or ``beam_angle`` and ``field_angle``
    (``linear``/``smoothstep``); ``warn`` also takes ``exponent``.
    Parameter ``cutoff_angle`` (float or None): a fixed cutoff cone (full angle, degrees).
    Parameter ``iterations``, ``lr``: of the Adam refinement (lr in units of 10 degrees).
    Parameter ``grid`` (int): grid points per fitted angle of the search.

    Returns → :class:`FitResult`: ``values`` the fitted full angles (degrees),
    ``info`` with ``rms``, ``tau`` (soft/hard), ``exponent`` (warn) and the
    profile's ``beam_angle``/``field_angle``/``cutoff_angle``.
    """
    import drjit as dr
    import drjit.auto.ad as ad
    theta_deg = np.asarray(theta_deg, dtype=np.float64).ravel()
    intensity = np.asarray(intensity, dtype=np.float64).ravel()
    if theta_deg.shape != intensity.shape or len(theta_deg) < 3:
        raise ValueError(f'theta_deg and intensity: need matching rows, at least 3; got '
                         f'{theta_deg.shape} and {intensity.shape}')
    if not (np.isfinite(theta_deg).all() and np.isfinite(intensity).all()):
        raise ValueError('theta_deg and intensity must be finite')
    if np.any(np.diff(theta_deg) <= 0) or theta_deg[0] < 0 or theta_deg[-1] > 180:
        raise ValueError(f'theta_deg must increase within [0, 180] degrees; got {theta_deg[0]:g} .. '
                         f'{theta_deg[-1]:g}')
    if not intensity[0] > 0:
        raise ValueError(f'intensity on the axis (theta = {theta_deg[0]:g}) is {intensity[0]:g}; '
                         f'it normalises the table and must be positive')
    cls = profiles.profile_class(profile)
    if angles is None:
        angles = cls.defining_angles()
    angles = tuple(angles)
    relative = intensity / intensity[0]
    weights = _table_weights(theta_deg)
    weights = weights / weights.sum()
    u = profiles.angle_to_u(2 * theta_deg)

    def rms_np(values):
        # NumPy warnings off: a profile at the edge of its range may give NaN or Inf here,
        # which `usable` refuses (printing four RuntimeWarnings would tell the user nothing).
        with np.errstate(all='ignore'):
            return math.sqrt(float(np.sum(_table_rms(profile, values, u, relative, weights,
                                                     cutoff_angle))))

    def usable(values):
        """The RMS of angles the profile accepts and can evaluate in float64, else None.

        ``check_parameters`` lets through pairs whose ramp ends coincide in float64
        (a beam and field angle 1e-13 apart, as a near-constant table asks for), where
        the ramp divides by zero.
        """
        if not _valid_angles(profile, values, cutoff_angle):
            return None
        try:
            r = rms_np(values)
        except ArithmeticError:
            return None
        return r if math.isfinite(r) else None

    # Grid search: every fitted quantity from narrow to wide (exponent on a log scale).
    axes = []
    for name in angles:
        if name == 'exponent':
            axes.append(np.geomspace(0.05, 1e5, grid))
        else:
            axes.append(np.linspace(0.2, 180.0, grid))
    best, best_rms = None, math.inf

    def search(axes):
        """The usable grid point of least RMS, if less than ``best_rms``: every point's RMS at once
        (the profiles broadcast over NumPy arrays), then validated from the least up, so that
        ``check_parameters`` (Python floats) runs on a few points, not on the whole grid."""
        nonlocal best, best_rms
        combos = np.stack(np.meshgrid(*axes, indexing='ij'), -1).reshape(-1, len(angles))
        with np.errstate(all='ignore'):
            columns = {name: combos[:, k:k + 1] for k, name in enumerate(angles)}
            r = np.sqrt(np.sum(_table_rms(profile, columns, u, relative, weights, cutoff_angle), axis=-1))
        r = np.where(np.isfinite(r), r, np.inf)
        for k in np.argsort(r, kind='stable'):
            if not r[k] < best_rms:
                return
            values = dict(zip(angles, (float(v) for v in combos[k])))
            found = usable(values)  # the scalar RMS of a valid point
            if found is not None and found < best_rms:
                best, best_rms = values, found
                return

    search(axes)
    if best is None:
        raise profiles.ProfileError(f"profile '{profile}': no valid {' and '.join(angles)} found")
    # Zoom in around the best point: where it lies on a limit that ties two angles (smoothstep's
    # field <= 1.27 beam), Adam can only creep along the limit, and the coarse grid meets it rarely.
    spacing = [axis[1] - axis[0] if name != 'exponent' else None for name, axis in zip(angles, axes)]
    for _ in range(3):
        zoom = []
        for i, name in enumerate(angles):
            centre = best[name]
            if name == 'exponent':
                zoom.append(centre * np.geomspace(0.8, 1.25, 21))
            else:
                zoom.append(np.clip(centre + np.linspace(-2, 2, 21) * spacing[i], 1e-3, 180.0))
                spacing[i] /= 5
        search(zoom)

    # Refinement with the engine (variables in units of 10 degrees; exponent as a logarithm).
    def to_x(values):
        return {n: [math.log(v) if n == 'exponent' else v / ANGLE_UNIT] for n, v in values.items()}

    def from_x(x):
        return {n: float(math.exp(x[n][0]) if n == 'exponent' else x[n][0] * ANGLE_UNIT) for n in x}

    u_ad, rel_ad, w_ad = ad.Float(u), ad.Float(relative), ad.Float(weights)

    def loss(x):
        values = {n: (dr.exp(v) if n == 'exponent' else v * ANGLE_UNIT) for n, v in x.items()}
        return dr.sum(_table_rms(profile, values, u_ad, rel_ad, w_ad, cutoff_angle))

    def valid(x):
        return usable(from_x(x)) is not None

    started = time.perf_counter()
    x, history = minimize(loss, to_x(best), valid, iterations, lr, Float=ad.Float)
    refined = from_x(x)
    values = refined if rms_np(refined) <= best_rms else best
    prof = profiles.make_profile(profile, cutoff_angle=cutoff_angle, **values)
    info = prof.describe()
    info['rms'] = rms_np(values)
    info['grid_rms'] = best_rms
    return FitResult(values=values, start=best, loss_history=history, loss=info['rms'] ** 2,
                     iterations=len(history), seconds=time.perf_counter() - started, info=info)


def fit_profiles(table, names=FAST_PROFILES, grid=200, iterations=200):
    """Every fast profile fitted to a table's relative, azimuth-averaged distribution.

    The engine is :func:`fit_table`: it minimises the solid-angle-weighted RMS
    of ``D(rho) - I(theta)/I(0)`` over the file's vertical angles, ``I`` being
    the average over the C-planes (:func:`measured.relative_profile`); each
    profile is fitted by its :meth:`~profiles.Profile.defining_angles`.  A fit
    is kept only if the snippet :func:`emitter_xml` writes for it (its angles
    as written: 6 significant digits, more where needed) passes :func:`profiles.check_parameters` and every
    figure is finite; the others are listed under ``failed`` with the reason.

    Parameter ``table`` (:class:`photometry.Photometry` or a path): it needs at
    least 3 vertical angles, starting at 0 with a positive axis intensity
    (else :class:`measured.MeasuredError` naming the file).
    Parameter ``names``: the profiles to fit (default: all of :data:`FAST_PROFILES`).
    Parameter ``grid``, ``iterations`` (int): of each :func:`fit_table` (its grid search, its
    Adam refinement); smaller is quicker and coarser.

    Returns → ``{"measured": {"beam_angle", "field_angle"}, "fits": {name:
    {"beam_angle", "field_angle", "tau", "rms"}}, "failed": {name: reason},
    "best": name or None}``: the ``quadspot ies --json`` document.  Full angles
    in degrees; ``tau`` is the cosine of half the outer cone, where ``D``
    reaches 0 (the paper's ``tau`` for ``soft``, ``hard`` and ``dual``; 0 for
    ``warn``); ``rms`` is the fitted figure; ``best`` has the lowest, None when
    no profile fits.  Every number is finite or None (valid JSON).
    """
    if not isinstance(table, photometry.Photometry):
        table = photometry.read(table)
    theta, relative = measured.relative_profile(table)
    if theta.size < 3:
        raise measured.MeasuredError(
            f"{table.path}: {theta.size} vertical angle(s) ({', '.join(f'{t:g}' for t in theta)} "
            f"degrees); fitting a profile needs at least 3")
    angles = measured.measured_angles(table)
    fits, failed = {}, {}
    for name in names:
        try:
            fits[name] = _fit_entry(name, theta, relative, grid, iterations)
        except (profiles.ProfileError, ValueError, ArithmeticError) as error:
            failed[name] = str(error)
    best = min(fits, key=lambda name: fits[name]['rms']) if fits else None
    return {'measured': {'beam_angle': angles['beam_angle'], 'field_angle': angles['field_angle']},
            'fits': fits, 'failed': failed, 'best': best}


def _fit_entry(name, theta, relative, grid, iterations):
    """One profile's entry of :func:`fit_profiles`; ProfileError when its snippet would not load."""
    result = fit_table(theta, relative, name, grid=grid, iterations=iterations)
    fitted = profiles.make_profile(name, **result.values)
    entry = {'beam_angle': float(fitted.beam_angle()), 'field_angle': float(fitted.field_angle()),
             'tau': float(1 - fitted.u_end), 'rms': float(result.info['rms'])}
    # The defining angles as fitted (and validated), not as derived back from the profile: a
    # fit on a limit (smoothstep's field = 1.27 beam) derived back may cross it by a rounding.
    entry.update({n: float(v) for n, v in result.values.items() if n in entry})
    bad = [key for key, value in entry.items() if not math.isfinite(value)]
    if bad:
        raise profiles.ProfileError(f"profile '{name}': the fit gives {', '.join(bad)} = "
                                    f"{', '.join(str(entry[k]) for k in bad)}")
    # The snippet's values, as emitter_xml writes them, must load.
    written = snippet_angles(name, entry)
    profiles.check_parameters(name, **written)
    profiles.make_profile(name, **written).flux()  # evaluable (no division by zero)
    return entry
