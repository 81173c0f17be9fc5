"""Render the README image of the stage-plot section: the Vectorworks theatre (scene_objects.mvr).

    .venv/bin/python docs/make_stage_images.py [--spp 256] [--resolution 640x400] [--haze 0.04]

Reads ../shared/stage/scene_objects.mvr, renders it with `quadspot mvr`'s scene
(auto front-of-house camera, haze) and writes docs/images/theatre.png. The
image is exposed so that the 99.5th percentile of the luminance is white (the
factor is printed). The README image: --spp 512 --resolution 640x400 --haze 0.015.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--spp', type=int, default=256)
    parser.add_argument('--resolution', default='640x400')
    parser.add_argument('--haze', type=float, default=0.015, help='sigma_t per metre; 0: no haze')
    parser.add_argument('--plot', default=str(ROOT.parent / 'shared' / 'stage' / 'scene_objects.mvr'))
    parser.add_argument('-o', '--output', default=str(ROOT / 'docs' / 'images' / 'theatre.png'))
    args = parser.parse_args(argv)
    import mitsuba as mi
    mi.set_variant('llvm_ad_rgb')
    import mi_quadspot  # noqa: F401
    from mi_quadspot import exr
    from mi_quadspot.scene import render_passes
    from mi_quadspot.stage import mvr, scene
    width, height = (int(v) for v in args.resolution.lower().split('x'))
    plot = mvr.read_mvr(args.plot)
    stage = scene.load_stage(plot, resolution=(width, height), spp=args.spp, haze=args.haze or None)
    start = time.perf_counter()
    image, done, _ = render_passes(stage, args.spp, min(args.spp, 16))
    seconds = time.perf_counter() - start
    luminance = image[..., :3] @ np.array([0.2126, 0.7152, 0.0722])
    exposure = 1.0 / float(np.percentile(luminance, 99.5))
    exr.write_png_preview(args.output, image * exposure)
    note = (f'{Path(args.plot).name}: {len(plot.beams)} beams, {width}x{height}, {done} spp, '
            f'haze sigma_t {args.haze}, exposure x{exposure:.3g}, {seconds:.1f} s')
    print(note)


if __name__ == '__main__':
    main()
