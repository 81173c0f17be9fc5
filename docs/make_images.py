"""Render the README's images into docs/images/: Figure 7, Figures 4-6, the stage, the haze, the gobo and the rig.

Run from anywhere: ``.venv/bin/python docs/make_images.py [--scale 0.5] [--spp-scale 0.25]``
(about a minute on two cores at the defaults).  Every image comes from the
project's own scenes and code: ``quadspot plot`` for Figure 7 and the
``quadspot render`` pass loop for the renders.
"""

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SCENES = ROOT / 'scenes'
OUT = ROOT / 'docs' / 'images'


def render(scene_file, scale, spp_scale, **parameters):
    """A linear RGB render of a project scene at ``scale`` times its default size."""
    from mi_quadspot.scene import DEFAULT_VARIANT, load_scene, render_passes
    scene = load_scene(scene_file, DEFAULT_VARIANT, parameters)
    film = scene.sensors()[0].film()
    if scale != 1:
        width, height = (max(8, int(round(s * scale))) for s in film.size())
        scene = load_scene(scene_file, DEFAULT_VARIANT, parameters, (width, height))
    spp = max(1, int(round(scene.sensors()[0].sampler().sample_count() * spp_scale)))
    image, _, _ = render_passes(scene, spp, passes=min(spp, 8))
    return image


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--scale', type=float, default=1.0, help='resolution factor (default 1)')
    parser.add_argument('--spp-scale', type=float, default=1.0, help='samples-per-pixel factor (default 1)')
    parser.add_argument('--out', type=Path, default=OUT)
    args = parser.parse_args(argv)

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from mi_quadspot import exr
    from mi_quadspot.plots import figure7

    out = args.out
    out.mkdir(parents=True, exist_ok=True)

    # Figure 7: the three profiles with a 15 degree field angle.
    ax = figure7(15.0)
    ax.figure.tight_layout()
    ax.figure.savefig(out / 'figure7.png', dpi=120)
    plt.close(ax.figure)

    # Figures 4-6: one scene, warn / soft / hard with the same field angle.
    titles = {'warn': 'Fig. 4: Warn (cos^C)', 'soft': 'Fig. 5: soft edge (eq. 3)',
              'hard': 'Fig. 6: hard edge (eq. 12)'}
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.3))
    for ax, profile in zip(axes, titles):
        image = render(SCENES / 'figures.xml', args.scale, args.spp_scale, profile=profile)
        ax.imshow(exr.srgb_encode(image))
        ax.set_title(titles[profile] + ', field 40 deg', fontsize=10)
        ax.axis('off')
    fig.tight_layout()
    fig.savefig(out / 'figures_4_5_6.png', dpi=100)
    plt.close(fig)

    for name in ('stage', 'haze', 'gobo', 'rig'):
        image = render(SCENES / f'{name}.xml', args.scale, args.spp_scale)
        exr.write_png_preview(out / f'{name}.png', image)

    # The gobo texture itself.
    from mi_quadspot import gobo
    exr.write_png_preview(out / 'gobo_pattern.png', gobo.star()[..., None])
    for path in sorted(out.glob('*.png')):
        print(path.relative_to(ROOT) if path.is_relative_to(ROOT) else path)


if __name__ == '__main__':
    main()
