"""Files of a batch: atomic writes, the manifest, the contact sheet."""

import json
import os
import re
import uuid
from pathlib import Path

import numpy as np

__all__ = ['atomic_write', 'write_json', 'read_manifest', 'remove_stale_temporaries', 'contact_sheet',
           'MANIFEST', 'CONTACT']

MANIFEST = 'manifest.json'
CONTACT = 'contact.png'
_TEMPORARY = re.compile(r'^\..+\.[0-9a-f]{32}\.tmp(\.\w+)?$')


def atomic_write(path, write):
    """Write ``path`` through ``write(temporary_path)`` so that it appears complete or not at all.

    The temporary file is in the same folder (one file system, so
    ``os.replace`` is an atomic rename), named ``.<name>.<random>.tmp<suffix>``
    (the suffix kept: writers choose the format from it), flushed to disk,
    then renamed over ``path``.  If ``write`` raises, the temporary file is
    removed and ``path`` keeps its old content.  Returns → ``path``.
    """
    path = Path(path)
    temporary = path.with_name(f'.{path.stem}.{uuid.uuid4().hex}.tmp{path.suffix}')
    try:
        write(temporary)
        descriptor = os.open(temporary, os.O_RDONLY)
        try:
            os.fsync(descriptor)
        finally:
            os.close(descriptor)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    return path


def write_json(path, data):
    """Atomically write ``data`` as indented JSON."""
    return atomic_write(path, lambda p: Path(p).write_text(json.dumps(data, indent=1) + '\n'))


def read_manifest(folder):
    """The manifest of an earlier run in ``folder`` as a dict (empty if none or unreadable)."""
    try:
        data = json.loads((Path(folder) / MANIFEST).read_text())
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def remove_stale_temporaries(folder):
    """Remove temporary files (:func:`atomic_write`'s names) left by a process that died while writing."""
    removed = []
    for path in Path(folder).iterdir():
        if _TEMPORARY.match(path.name) and path.is_file():
            path.unlink(missing_ok=True)
            removed.append(path.name)
    return removed


def contact_sheet(path, tiles, columns=None, width=200):
    """A labelled contact sheet: ``tiles`` is a list of ``(png path or None, title, subtitle)``; None draws a failed tile.

    Thumbnails keep their aspect ratio at ``width`` pixels; labels use
    Pillow's built-in bitmap font.  Written atomically.  Returns → ``path``.
    """
    from PIL import Image, ImageDraw, ImageFont
    font = ImageFont.load_default()
    images = []
    for png, *_ in tiles:
        try:
            images.append(Image.open(png).convert('RGB') if png else None)
        except OSError:
            images.append(None)
    shapes = [im.size for im in images if im is not None] or [(16, 9)]
    aspect = shapes[0][1] / shapes[0][0]
    height = max(1, round(width * aspect))
    label = 26
    columns = columns or max(1, min(6, int(np.ceil(np.sqrt(len(tiles) * 1.5)))))
    rows = -(-len(tiles) // columns)
    gap = 4
    sheet = Image.new('RGB', (columns * (width + gap) + gap, rows * (height + label + gap) + gap), (24, 24, 24))
    draw = ImageDraw.Draw(sheet)
    for k, ((png, title, subtitle), image) in enumerate(zip(tiles, images)):
        x = gap + (k % columns) * (width + gap)
        y = gap + (k // columns) * (height + label + gap)
        if image is None:
            draw.rectangle([x, y, x + width - 1, y + height - 1], fill=(90, 20, 20))
            draw.text((x + 6, y + 6), 'FAILED', fill=(255, 200, 200), font=font)
        else:
            sheet.paste(image.resize((width, height), Image.LANCZOS), (x, y))
        draw.text((x + 2, y + height + 2), _fit(draw, title, font, width), fill=(240, 240, 240), font=font)
        draw.text((x + 2, y + height + 13), _fit(draw, subtitle or '', font, width), fill=(160, 160, 160), font=font)
    return atomic_write(path, lambda p: sheet.save(p, format='PNG'))


def _fit(draw, text, font, width):
    """``text`` cut with an ellipsis to fit ``width`` pixels."""
    if draw.textlength(text, font=font) <= width - 4:
        return text
    while text and draw.textlength(text + '...', font=font) > width - 4:
        text = text[:-1]
    return text + '...'
