"""Files of a batch: atomic writes, the manifest, the contact sheet."""

import contextlib
import fcntl
import json
import os
import re
import uuid
from pathlib import Path

import numpy as np

__all__ = ['atomic_write', 'write_json', 'read_manifest', 'finished_looks', 'lock_folder', 'FolderBusy',
           'remove_stale_temporaries', 'contact_sheet', 'MANIFEST', 'CONTACT', 'LOCK']

MANIFEST = 'manifest.json'
CONTACT = 'contact.png'
#: Held (flock) by the batch writing into a folder: a second batch into it is refused.
LOCK = '.quadspot-batch.lock'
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


def finished_looks(folder):
    """``{name: entry}`` of the looks an earlier run in ``folder`` recorded as ``ok``, where the entry
    can be trusted: a string name, digest and status, and the files the worker writes for that
    name (``<name>.exr``, ``<name>.png``) and no others, so that a manifest edited or written by
    something else never makes a rerun skip a look or read a file outside the folder.  Entries
    of any other shape are left out: their looks are rendered again."""
    looks = read_manifest(folder).get('looks')
    trusted = {}
    for entry in looks if isinstance(looks, list) else ():
        if not isinstance(entry, dict):
            continue
        name = entry.get('name')
        if (isinstance(name, str) and entry.get('status') == 'ok' and isinstance(entry.get('digest'), str)
                and entry.get('file') == f'{name}.exr' and entry.get('png') == f'{name}.png'
                and '/' not in name and '\\' not in name and not name.startswith('.')):
            trusted[name] = entry
    return trusted


class FolderBusy(RuntimeError):
    """Another batch holds the output folder."""


@contextlib.contextmanager
def lock_folder(folder):
    """Hold :data:`LOCK` in ``folder`` (an exclusive ``flock``) for the block, or FolderBusy at once
    when another process holds it.  The lock goes with the process (a killed batch leaves a file
    that locks nothing); the file is removed on release, and a holder checks after locking that the
    file it locked is still the one in the folder (another may have just removed it)."""
    path = Path(folder) / LOCK
    for _ in range(3):
        handle = open(path, 'a+')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.seek(0)
            holder = handle.read().strip() or 'another process'
            handle.close()
            raise FolderBusy(f"output folder '{folder}' is in use by another quadspot batch ({holder}); "
                             f"wait for it to finish or give another folder") from None
        try:
            same = os.stat(path).st_ino == os.fstat(handle.fileno()).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        handle.close()  # locked a file its holder had just removed: take the new one
    else:
        raise FolderBusy(f"output folder '{folder}': its lock file {LOCK} keeps changing")
    try:
        handle.seek(0)
        handle.truncate()
        handle.write(f'pid {os.getpid()}\n')
        handle.flush()
        yield path
    finally:
        path.unlink(missing_ok=True)
        handle.close()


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
