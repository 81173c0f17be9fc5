"""``quadspot info``: the derived values of a profile (tau, angles, flux, shape parameters)."""

import math

import numpy as np

from .. import fixtures, profiles
from ..profiles import SHAPE_PARAMETERS
from ..scene import DEFAULT_VARIANT, describe_lights, load_scene
from .common import CLIError, add_subcommand, check_finite, json_text, parse_defines

EPILOG = """\
examples:
  quadspot info --profile soft --field-angle 15
      the paper's worked example (Discussion): a 15 degree field angle
      gives a 9.8 degree beam angle
  quadspot info --profile hard --beam-angle 20 --json
  quadspot info --profile dual --beam-angle 7 --field-angle 15
  quadspot info --fixture source4_26
  quadspot info --scene scenes/rig.xml
      every light of a scene, each fixture of a quadrig rig included
"""

#: Text labels and units of the summary's keys; a key without one is printed by its name.
LABELS = {
    'profile': ('profile', ''),
    'fixture': ('fixture', ''),
    'tau': ('tau (cos of half the outer cone)', ''),
    'exponent': ('exponent C (cos^C)', ''),
    'k': ('k (dual: (rho - tau) / ((1 - tau) + k (1 - rho)))', ''),
    'inner_angle': ('ramp inner angle', 'deg (full)'),
    'outer_angle': ('ramp outer angle', 'deg (full)'),
    'cos_falloff_start': ('cos falloff start', ''),
    'cos_falloff_end': ('cos falloff end', ''),
    'beam_angle': ('beam angle (50%)', 'deg (full)'),
    'field_angle': ('field angle (10%)', 'deg (full)'),
    'cutoff_angle': ('cutoff angle (0%)', 'deg (full)'),
    'flux': ('flux per unit axis intensity', 'sr (W per W/sr)'),
    'warn_exponent_same_field': ('Warn exponent, same field angle', ''),
    'source': ('source', ''),
}


def add_angle_options(parser):
    """``--profile``, one option per profile parameter, ``--fixture``."""
    parser.add_argument('--profile', choices=list(profiles.PROFILES),
                        help="profile (default: soft, or the fixture's)")
    helps = {'beam_angle': 'full beam angle (50%%), degrees',
             'field_angle': 'full field angle (10%%), degrees',
             'exponent': 'warn only: the exponent of cos^C',
             'cutoff_angle': 'full angle of an outer cone, zero outside (degrees)'}
    for name in profiles.ANGLE_PARAMETERS:
        parser.add_argument('--' + name.replace('_', '-'), type=float,
                            metavar='C' if name == 'exponent' else 'A', help=helps[name])
    parser.add_argument('--fixture', help='a stage luminaire preset (see mi_quadspot.fixtures)')


def profile_from_args(args):
    """``(profile object, fixture name or None)`` from the angle options; ProfileError if invalid."""
    angles = {name: getattr(args, name) for name in profiles.ANGLE_PARAMETERS
              if getattr(args, name) is not None}
    if args.fixture:
        name, angles = fixtures.resolve(args.fixture, args.profile, angles)
    else:
        name = args.profile or 'soft'
        if not any(k in angles for k in SHAPE_PARAMETERS):
            raise CLIError("give --beam-angle or --field-angle (full angles in degrees), "
                           "or --fixture; e.g. quadspot info --profile soft --field-angle 15")
    given = ', '.join(f"--{k.replace('_', '-')} {v:g}" for k, v in angles.items())
    try:
        with np.errstate(all='raise'):  # NumPy's warnings become errors named below
            profile = profiles.make_profile(name, **angles)
            summary = profile.describe()
    except ArithmeticError as error:
        # Values check_parameters lets through but float64 cannot carry (a field angle
        # of 1e-300 degrees: its versine underflows to 0 and the profile divides by it).
        raise CLIError(f"profile '{name}' with {given}: too narrow to compute in float64 "
                       f"({error})") from None
    collapsed = [k for k in ('beam_angle', 'field_angle') if not summary.get(k, 1.0) > 0]
    if collapsed:
        raise CLIError(f"profile '{name}' with {given}: too narrow to compute in float64 "
                       f"(the derived {' and '.join(collapsed)} underflow to 0)")
    return profile, args.fixture


def info_dict(profile, fixture=None):
    """The ``info`` summary: :meth:`profiles.Profile.describe` plus ``tau`` and the Warn exponent of equal field angle."""
    info = profile.describe()
    info.setdefault('tau', None)  # only the quadratic and dual profiles have one
    try:
        with np.errstate(all='ignore'):  # a NaN here means "no such Warn profile": None below
            warn = profiles.Warn.from_angles(field_angle=info['field_angle'])
            exponent = profiles.to_float(warn.exponent)
        # None where no Warn profile has this field angle (at 180 degrees its exponent is 0/0).
        info['warn_exponent_same_field'] = exponent if math.isfinite(exponent) else None
    except (profiles.ProfileError, ValueError, ArithmeticError):
        info['warn_exponent_same_field'] = None
    if fixture:
        info['fixture'] = fixture
        info['source'] = fixtures.FIXTURES[fixture]['source']
    return info


def text_lines(info):
    """One line per value of the summary (every key, the shape parameters included)."""
    lines = []
    for key, value in info.items():
        if value is None:
            continue
        label, unit = LABELS.get(key, (key, ''))
        text = f'{value:.9f}' if key == 'tau' else f'{value:.6g}' if isinstance(value, float) else str(value)
        lines.append(f'{label:34s} {text} {unit}'.rstrip())
    return lines


def run_scene(args):
    """``info --scene``: every light of a scene (quadspots and each fixture of a rig)."""
    scene = load_scene(args.scene, args.variant, parse_defines(args.define))
    lights = describe_lights(scene)
    if args.json:
        print(json_text({'lights': [dict(name=name, **info) for name, info in lights]}))
        return 0
    for name, info in lights:
        print(f'{name}: ' + ', '.join(f'{k}={_short(v)}' for k, v in info.items() if k != 'type'))
    print(f'{len(lights)} light(s)')
    return 0


def _short(value):
    if isinstance(value, (list, tuple)):
        return ' '.join(_short(v) for v in value)
    return f'{value:.6g}' if isinstance(value, float) else str(value)


def run(args):
    if args.scene:
        given = [n for n in profiles.ANGLE_PARAMETERS + ('profile', 'fixture') if getattr(args, n) is not None]
        if given:
            raise CLIError(f"--scene describes the scene's own lights; drop --{given[0].replace('_', '-')}")
        return run_scene(args)
    profile, fixture = profile_from_args(args)
    info = info_dict(profile, fixture)
    if args.json:
        print(json_text(info))
    else:
        check_finite(info, f"profile '{info['profile']}'")
        print('\n'.join(text_lines(info)))
    return 0


def add_parser(subparsers):
    parser = add_subcommand(subparsers, 'info', run, EPILOG, help='angles, tau and flux of a profile',
                            description='Derived values of a profile (full angles in degrees).')
    add_angle_options(parser)
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--scene', metavar='SCENE.xml',
                        help="instead of a profile: every light of a scene (a rig's fixtures included)")
    parser.add_argument('--variant', default=DEFAULT_VARIANT,
                        help=f'with --scene: Mitsuba variant (default {DEFAULT_VARIANT})')
    parser.add_argument('-D', dest='define', action='append', metavar='KEY=VALUE',
                        help="with --scene: set a scene $parameter (repeatable)")
    return parser
