"""Plots: the paper's Figure 7 and a photometric file against the fast profiles fitted to it (matplotlib)."""

import math

import numpy as np

from . import measured, profiles
from .fit import snippet_angles

__all__ = ['figure7', 'plot_fits']


def figure7(field_angle=15.0, axis='angle', ax=None):
    """Draw the paper's Figure 7: Warn, soft and hard with one field angle; returns the axes.

    Parameter ``field_angle`` (float): full angle in degrees.
    Parameter ``axis`` (str): ``'angle'`` (angle from the beam axis, degrees) or ``'rho'`` (its cosine).
    Beam angles are marked per profile, the common field angle once.
    """
    if ax is None:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        _, ax = plt.subplots(figsize=(7, 4.2))
    curves = [('warn', 'Warn, eq. 1', 'C0', '-'), ('soft', 'soft edge, eq. 3', 'C1', '-'),
              ('hard', 'hard edge, eq. 12', 'C2', '-')]
    made = {name: profiles.make_profile(name, field_angle=field_angle) for name, *_ in curves}
    widest = max(profiles.to_float(p.cutoff_angle()) for n, p in made.items() if n != 'warn')
    half = np.linspace(0.0, 0.5 * min(180.0, 1.25 * widest), 801)
    u = profiles.angle_to_u(2 * half)
    x = half if axis == 'angle' else 1 - u

    def at(full):
        return 0.5 * full if axis == 'angle' else math.cos(math.radians(0.5 * full))

    for name, label, color, style in curves:
        p = made[name]
        beam = profiles.to_float(p.beam_angle())
        extra = f', C = {profiles.to_float(p.exponent):.1f}' if name == 'warn' else ''
        ax.plot(x, p.value(u), color=color, ls=style, label=f'{label}: beam {beam:.1f} deg{extra}')
        ax.plot([at(beam)], [0.5], 'o', color=color, ms=5)
        ax.axvline(at(beam), color=color, ls=':', lw=1)
    ax.axvline(at(field_angle), color='k', ls='--', lw=1, label=f'field angle {field_angle:g} deg (10%)')
    ax.axhline(0.5, color='0.6', lw=0.8)
    ax.axhline(0.1, color='0.6', lw=0.8)
    ax.set_ylim(0, 1.05)
    if axis == 'angle':
        ax.set_xlim(0, half[-1])
        ax.set_xlabel('angle from the beam axis (degrees; half the full angle)')
    else:
        ax.set_xlim(x[-1], 1.0)
        ax.set_xlabel(r'$\rho$ = cosine of the angle from the beam axis')
    ax.set_ylabel('D (relative intensity)')
    ax.set_title(f'Figure 7: profiles with a {field_angle:g} degree field angle (full angles)')
    ax.legend(fontsize=8, loc='upper right' if axis == 'angle' else 'upper left')
    return ax


def plot_fits(table, result, output, ax=None):
    """Draw the measured relative distribution against every fitted profile; save to ``output`` (or draw on ``ax``)."""
    import matplotlib
    if ax is None:
        matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    theta, relative = measured.relative_profile(table)
    own = ax is None
    if own:
        _, ax = plt.subplots(figsize=(7, 4.2))
    if table.horizontal_angles.size > 1:
        axis = table.candela[:, 0]
        for k, row in enumerate(table.candela):
            ax.plot(theta, row / axis[k] if axis[k] > 0 else row * 0, color='0.8', lw=0.7,
                    label='C-planes' if k == 0 else None)
    ax.plot(theta, relative, 'k.', ms=4, label='measured (C-plane average)')
    x = np.linspace(0, theta[-1], 721)
    for name, fit in result['fits'].items():
        profile = profiles.make_profile(name, **snippet_angles(name, fit))  # as the snippet has it
        width = 2.2 if name == result['best'] else 1.0
        ax.plot(x, profile.value(profiles.angle_to_u(2 * x)), lw=width,
                label=f"{name}: beam {fit['beam_angle']:.1f}, field {fit['field_angle']:.1f}, "
                      f"rms {fit['rms']:.4f}")
    ax.axhline(0.5, color='0.6', lw=0.5, ls=':')
    ax.axhline(0.1, color='0.6', lw=0.5, ls=':')
    m = result['measured']
    shown = {k: 'undefined' if m[k] is None else f'{m[k]:.1f}' for k in ('beam_angle', 'field_angle')}
    ax.set_title(f"{table.path.split('/')[-1]}: measured beam {shown['beam_angle']}, "
                 f"field {shown['field_angle']} deg (full)", fontsize=9)
    ax.set_xlabel('angle from the axis (degrees; half of the full angle)')
    ax.set_ylabel('I / I(0)')
    ax.set_xlim(0, min(theta[-1], 1.6 * (m['field_angle'] or 2 * theta[-1]) / 2 + 10))
    ax.set_ylim(0, 1.05 * max(1.0, float(relative.max())))
    ax.legend(fontsize=7)
    if own:
        plt.tight_layout()
        plt.savefig(output, dpi=120)
        plt.close()
    return ax
