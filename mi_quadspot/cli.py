"""The ``quadspot`` command line: render scenes, describe profiles, plot the paper's Figure 7."""

import argparse
import json
import math
import os
import re
import signal
import sys
import threading
import time
from pathlib import Path

from . import profiles

__all__ = ['main', 'build_parser', 'CLIError', 'one_line_error']

DEFAULT_VARIANT = 'llvm_ad_rgb'

#: Optional subcommands of other modules: (module, function); ``function(subparsers)``
#: adds a parser whose ``func(args)`` runs it (returns an exit code or None).
PLUGIN_COMMANDS = (('mi_quadspot.fit', 'add_cli'), ('mi_quadspot.photometry_cli', 'add_cli'),
                   ('mi_quadspot.stage.command', 'add_cli'))

DESCRIPTION = """\
Spotlights with the soft and hard edged profiles of Hast, Barrera and
Bengtsson (WSCG 2004) in Mitsuba 3. All angles are FULL angles in degrees:
beam angle at 50% of the axis intensity, field angle at 10%."""

INFO_EPILOG = """\
examples:
  quadspot info --profile soft --field-angle 15
      the paper's worked example (Discussion): a 15 degree field angle
      gives a 9.8 degree beam angle
  quadspot info --profile hard --beam-angle 20 --json
  quadspot info --profile smoothstep --beam-angle 20 --field-angle 24
  quadspot info --fixture source4_26
"""

RENDER_EPILOG = """\
examples:
  quadspot render scenes/stage.xml -o out/stage.exr
  quadspot render scenes/figures.xml -o out/hard.exr -D profile=hard --spp 64
  quadspot render scenes/haze.xml -o out/haze.exr --resolution 320x240

Writes OUT.exr (float RGB, header attributes quadspot:*) and OUT.png (sRGB
preview). Ctrl-C stops after the current pass and writes the passes done.
"""


class CLIError(Exception):
    """A user error: printed as one line ``quadspot: error: ...``, exit code 2."""


# ---------------------------------------------------------------------------
# Errors.
# ---------------------------------------------------------------------------

_SOURCE_TAG = re.compile(r'\[[\w.]+\.(?:cpp|h):\d+\]\s*')


def one_line_error(error):
    """One line from an exception: Mitsuba's source tags and Python tracebacks stripped, position kept."""
    text = str(error) or type(error).__name__
    text = _SOURCE_TAG.sub('', text)
    if 'Traceback (most recent call last)' in text:
        # A Python plugin failed inside Mitsuba's parser: keep "At FILE (line L, col C)"
        # and the exception's own last line.
        head, _, tail = text.partition('Traceback (most recent call last)')
        last = [line.strip() for line in tail.splitlines() if line.strip()][-1]
        last = re.sub(r'^(?:[\w.]+\.)?(\w+(?:Error|Exception)):\s*', '', last)
        text = head.rstrip(': \n') + ': ' + last
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return ' '.join(line.lstrip('- ') if i else line for i, line in enumerate(lines))


# ---------------------------------------------------------------------------
# render
# ---------------------------------------------------------------------------

def _parse_defines(defines):
    params = {}
    for item in defines or ():
        key, sep, value = item.partition('=')
        if not sep or not key:
            raise CLIError(f"-D {item!r}: expected key=value (a scene $parameter)")
        params[key.strip()] = value
    return params


def _parse_resolution(text):
    match = re.fullmatch(r'\s*(\d+)\s*[xX]\s*(\d+)\s*', text or '')
    if not match or int(match[1]) < 1 or int(match[2]) < 1:
        raise CLIError(f"--resolution {text!r}: expected WIDTHxHEIGHT in pixels, e.g. 320x240")
    return int(match[1]), int(match[2])


def _set_variant(variant):
    import mitsuba as mi
    if variant not in mi.variants():
        raise CLIError(f"--variant {variant!r} is not available; choose one of {', '.join(mi.variants())}")
    import mi_quadspot
    mi.set_variant(variant)  # mi_quadspot registers quadspot for it (variant callback)
    mi_quadspot.check_llvm(variant)
    if variant not in mi_quadspot._registered:
        mi_quadspot.register(variant)
    return mi


def load_scene(path, variant=DEFAULT_VARIANT, parameters=None, resolution=None):
    """Load a scene file with ``$parameters`` (strings) and optional ``(width, height)``.

    ``resolution`` is passed as the parameters ``resx`` and ``resy``, which
    the project's scenes declare; a scene that does not use them gets its
    film resized through ``mi.traverse`` instead.  Raises CLIError with a
    one-line message.
    """
    mi = _set_variant(variant)
    path = Path(path)
    if not path.is_file():
        raise CLIError(f"scene file '{path}' does not exist")
    parameters = dict(parameters or {})
    if resolution is not None:
        sized = dict(parameters, resx=str(resolution[0]), resy=str(resolution[1]))
        try:
            return _load(mi, path, sized)
        except CLIError as error:
            if '$resx' not in str(error) and '$resy' not in str(error):
                raise
        scene = _load(mi, path, parameters)
        params = mi.traverse(scene)
        keys = [k for k in params.keys() if k.endswith('film.size')]
        if not keys:
            raise CLIError(f"--resolution: the film of '{path}' cannot be resized")
        params[keys[0]] = mi.ScalarVector2u(*resolution)
        params.update()
        return scene
    return _load(mi, path, parameters)


def _load(mi, path, parameters):
    try:
        return mi.load_file(str(path), **parameters)
    except RuntimeError as error:
        message = one_line_error(error)
        if 'unused parameters' in message:
            unused = re.findall(r'\$(\w+)=', message)
            raise CLIError(f"unknown scene parameter(s) {', '.join('$' + u for u in unused)} "
                           f"given with -D: '{path}' does not use them") from error
        raise CLIError(message) from error


class Progress:
    """A plain-text progress bar on stderr, redrawn in place."""

    def __init__(self, total, stream=None, width=30, enabled=True):
        self.total, self.width, self.enabled = total, width, enabled
        self.stream = stream or sys.stderr
        self.start = time.perf_counter()

    def update(self, done, passes_done, passes):
        if not self.enabled:
            return
        filled = int(self.width * done / self.total)
        elapsed = time.perf_counter() - self.start
        self.stream.write(f"\rrendering [{'#' * filled}{'.' * (self.width - filled)}] "
                          f"{done}/{self.total} spp, pass {passes_done}/{passes}, {elapsed:.1f} s")
        self.stream.flush()

    def finish(self, note=''):
        if self.enabled:
            self.stream.write(note + '\n')
            self.stream.flush()


def render_passes(scene, spp, passes, progress=None):
    """Render ``spp`` samples per pixel in ``passes`` passes (seeds 0, 1, ...) and average them.

    Returns ``(image, spp_done, interrupted)``.  A first Ctrl-C (SIGINT) lets
    the pass in flight finish and stops; a second one, or a KeyboardInterrupt
    from elsewhere, drops that pass.  Either way ``image`` is the average of
    the completed passes (None when none completed).
    """
    import drjit as dr
    import mitsuba as mi
    import numpy as np
    passes = max(1, min(passes, spp))
    counts = [spp // passes + (1 if i < spp % passes else 0) for i in range(passes)]
    state = {'stop': False}

    def on_sigint(signum, frame):
        if state['stop']:
            raise KeyboardInterrupt
        state['stop'] = True
        sys.stderr.write('\nquadspot: stopping after this pass (Ctrl-C again to drop it)\n')

    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGINT, on_sigint)
    total, done = None, 0
    try:
        for index, count in enumerate(counts):
            if state['stop']:
                break
            try:
                image = mi.render(scene, spp=count, seed=index)
                dr.eval(image)
                value = np.array(image, dtype=np.float64) * count
            except KeyboardInterrupt:
                state['stop'] = True
                break
            total = value if total is None else total + value
            done += count
            if progress is not None:
                progress.update(done, index + 1, passes)
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    interrupted = done < spp
    image = None if total is None else (total / done).astype(np.float32)
    return image, done, interrupted


def cmd_render(args):
    import mitsuba as mi
    import mi_quadspot
    from . import exr
    output = Path(args.output)
    if output.suffix.lower() != '.exr':
        raise CLIError(f"-o {args.output!r}: the output must be an .exr file (a .png preview is "
                       f"written next to it)")
    parameters = _parse_defines(args.define)
    resolution = _parse_resolution(args.resolution) if args.resolution else None
    scene = load_scene(args.scene, args.variant, parameters, resolution)
    sensor = scene.sensors()[0]
    spp = args.spp if args.spp is not None else sensor.sampler().sample_count()
    if spp < 1:
        raise CLIError(f"--spp {spp}: must be at least 1")
    passes = args.passes if args.passes is not None else min(spp, 16)
    if passes < 1:
        raise CLIError(f"--passes {passes}: must be at least 1")
    progress = Progress(spp, enabled=not args.quiet)
    start = time.perf_counter()
    image, done, interrupted = render_passes(scene, spp, passes, progress)
    seconds = time.perf_counter() - start
    progress.finish(' (interrupted)' if interrupted else '')
    if image is None:
        print("quadspot: interrupted before the first pass finished; nothing written", file=sys.stderr)
        return 130
    size = sensor.film().size()
    metadata = {
        'scene': str(Path(args.scene).resolve()),
        'variant': args.variant,
        'spp': done,
        'spp_requested': spp,
        'passes': passes,
        'resolution': f'{size[0]}x{size[1]}',
        'parameters': json.dumps(parameters, sort_keys=True),
        'render_seconds': f'{seconds:.3f}',
        'interrupted': 'true' if interrupted else 'false',
        'mitsuba_version': mi.__version__,
        'mi_quadspot_version': mi_quadspot.__version__,
    }
    metadata.update(exr.quadspot_metadata(scene))
    exr.write_exr(output, image, metadata)
    preview = exr.write_png_preview(output.with_suffix('.png'), image)
    if not args.quiet:
        print(f"wrote {output} and {preview} ({done} spp, {seconds:.1f} s)", file=sys.stderr)
    return 130 if interrupted else 0


# ---------------------------------------------------------------------------
# info
# ---------------------------------------------------------------------------

def profile_from_args(args):
    """``(profile object, fixture name or None)`` from info's/plot's options; ProfileError if invalid."""
    angles = {name: getattr(args, name) for name in
              ('beam_angle', 'field_angle', 'exponent', 'cutoff_angle') if getattr(args, name) is not None}
    if args.fixture:
        from .fixtures import resolve
        name, angles = resolve(args.fixture, args.profile, angles)
    else:
        name = args.profile or 'soft'
        if not any(k in angles for k in ('beam_angle', 'field_angle', 'exponent')):
            raise CLIError("give --beam-angle or --field-angle (full angles in degrees), "
                           "or --fixture; e.g. quadspot info --profile soft --field-angle 15")
    return profiles.make_profile(name, **angles), args.fixture


def info_dict(profile, fixture=None):
    """The ``info`` summary: :meth:`profiles.Profile.describe` plus ``tau`` and the Warn exponent of equal field angle."""
    info = profile.describe()
    info.setdefault('tau', None)  # only the quadratic profiles have one
    try:
        warn = profiles.Warn.from_angles(field_angle=info['field_angle'])
        info['warn_exponent_same_field'] = profiles.to_float(warn.exponent)
    except (ProfileError, ValueError, ZeroDivisionError):
        info['warn_exponent_same_field'] = None
    if fixture:
        from .fixtures import FIXTURES
        info['fixture'] = fixture
        info['source'] = FIXTURES[fixture]['source']
    return info


ProfileError = profiles.ProfileError

_INFO_LABELS = (
    ('profile', 'profile', ''),
    ('fixture', 'fixture', ''),
    ('tau', 'tau (cos of half the outer cone)', ''),
    ('exponent', 'exponent C (cos^C)', ''),
    ('inner_angle', 'ramp inner angle', 'deg (full)'),
    ('outer_angle', 'ramp outer angle', 'deg (full)'),
    ('cos_falloff_start', 'cos falloff start', ''),
    ('cos_falloff_end', 'cos falloff end', ''),
    ('beam_angle', 'beam angle (50%)', 'deg (full)'),
    ('field_angle', 'field angle (10%)', 'deg (full)'),
    ('cutoff_angle', 'cutoff angle (0%)', 'deg (full)'),
    ('flux', 'flux per unit axis intensity', 'sr (W per W/sr)'),
    ('warn_exponent_same_field', 'Warn exponent, same field angle', ''),
    ('source', 'source', ''),
)


def cmd_info(args):
    profile, fixture = profile_from_args(args)
    info = info_dict(profile, fixture)
    if args.json:
        print(json.dumps(info))
        return 0
    for key, label, unit in _INFO_LABELS:
        value = info.get(key)
        if value is None:
            continue
        text = f'{value:.6g}' if isinstance(value, float) else str(value)
        if key == 'tau':
            text = f'{value:.9f}'
        print(f'{label:34s} {text} {unit}'.rstrip())
    return 0


# ---------------------------------------------------------------------------
# plot: Figure 7
# ---------------------------------------------------------------------------

def figure7(field_angle=15.0, axis='angle', ax=None):
    """Draw the paper's Figure 7: Warn, soft and hard with one field angle; returns the axes.

    Parameter ``field_angle`` (float): full angle in degrees.
    Parameter ``axis`` (str): ``'angle'`` (angle from the beam axis, degrees) or ``'rho'`` (its cosine).
    Beam angles are marked per profile, the common field angle once.
    """
    import numpy as np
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


def cmd_plot(args):
    output = Path(args.output)
    if args.field_angle is None or not 0 < args.field_angle < 180:
        raise CLIError(f"--field-angle {args.field_angle}: a full angle in (0, 180) degrees")
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    ax = figure7(args.field_angle, args.x)
    output.parent.mkdir(parents=True, exist_ok=True)
    ax.figure.tight_layout()
    ax.figure.savefig(output, dpi=args.dpi)
    plt.close(ax.figure)
    print(f"wrote {output}", file=sys.stderr)
    return 0


# ---------------------------------------------------------------------------
# Parser and entry point.
# ---------------------------------------------------------------------------

def _angle_options(parser):
    parser.add_argument('--profile', choices=list(profiles.PROFILES),
                        help="profile (default: soft, or the fixture's)")
    parser.add_argument('--beam-angle', type=float, metavar='A', help='full beam angle (50%%), degrees')
    parser.add_argument('--field-angle', type=float, metavar='A', help='full field angle (10%%), degrees')
    parser.add_argument('--cutoff-angle', type=float, metavar='A',
                        help='full angle of an outer cone, zero outside (degrees)')
    parser.add_argument('--exponent', type=float, metavar='C', help="warn only: the exponent of cos^C")
    parser.add_argument('--fixture', help='a stage luminaire preset (see mi_quadspot.fixtures)')


def build_parser():
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument('--debug', action='store_true', default=argparse.SUPPRESS,
                        help='show the Python traceback of errors')
    parser = argparse.ArgumentParser(prog='quadspot', description=DESCRIPTION, parents=[common],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True

    info = sub.add_parser('info', parents=[common], help='angles, tau and flux of a profile',
                          description='Derived values of a profile (full angles in degrees).',
                          epilog=INFO_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    _angle_options(info)
    info.add_argument('--json', action='store_true', help='print one JSON object')
    info.set_defaults(func=cmd_info)

    render = sub.add_parser('render', parents=[common], help='render a scene to EXR and PNG',
                            description='Render a Mitsuba scene file in passes.',
                            epilog=RENDER_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    render.add_argument('scene', help='scene XML file')
    render.add_argument('-o', '--output', required=True, help='output .exr (a .png preview goes next to it)')
    render.add_argument('--spp', type=int, help="samples per pixel (default: the scene's sampler)")
    render.add_argument('--passes', type=int, help='number of passes (default: min(spp, 16))')
    render.add_argument('--variant', default=DEFAULT_VARIANT, help=f'Mitsuba variant (default {DEFAULT_VARIANT})')
    render.add_argument('--resolution', metavar='WxH', help='film size (sets the scene parameters $resx, $resy if it has them)')
    render.add_argument('-D', dest='define', action='append', metavar='KEY=VALUE',
                        help='set a scene $parameter, like mitsuba -D (repeatable)')
    render.add_argument('-q', '--quiet', action='store_true', help='no progress bar')
    render.set_defaults(func=cmd_render)

    plot = sub.add_parser('plot', parents=[common], help="the paper's Figure 7 as a PNG",
                          description="Figure 7 of the paper: Warn (same field angle), soft and hard "
                                      "profiles with beam and field angles marked.")
    plot.add_argument('--field-angle', type=float, default=15.0, metavar='A',
                      help='full field angle in degrees (default 15, as in the paper)')
    plot.add_argument('--x', choices=('angle', 'rho'), default='angle',
                      help='x axis: angle from the axis (default) or its cosine rho')
    plot.add_argument('--dpi', type=int, default=120)
    plot.add_argument('-o', '--output', required=True, help='output image (.png, .pdf, .svg)')
    plot.set_defaults(func=cmd_plot)

    import importlib
    for module_name, function in PLUGIN_COMMANDS:
        try:
            module = importlib.import_module(module_name)
        except ImportError:
            continue
        if hasattr(module, function):
            getattr(module, function)(sub)
    return parser


def main(argv=None):
    """Run the CLI; returns the exit code (0 ok, 2 error, 130 interrupted)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = '--debug' in argv
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = args.func(args)
    except KeyboardInterrupt:
        if debug:
            raise
        print('quadspot: interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `quadspot info ... | head`: not an error
        sys.stdout = open(os.devnull, 'w')
        return 0
    except Exception as error:  # every failure is one line; --debug shows the traceback
        if debug:
            raise
        print(f'quadspot: error: {one_line_error(error)}', file=sys.stderr)
        return 2
    return 0 if code is None else int(code)


if __name__ == '__main__':
    sys.exit(main())
