"""Strict readers for photometric files (IES LM-63, EULUMDAT): candela tables and their interpolation.

One module per concern: :mod:`.table` (the :class:`Photometry` table, its
C-plane symmetries and interpolation), :mod:`.lexer` (text, numbers and the
checks every format shares, :class:`PhotometryError`), and one reader per
format, :mod:`.ies` and :mod:`.ldt`, chosen by :func:`read` from
:data:`READERS`.

A new format: a module here with ``parse(path, lines, encoding)`` returning a
:class:`Photometry`, ``announced(lines)``, ``plausible(lines)`` and
``EXPECTED``, and one row in :data:`READERS`.
"""

# NumPy only on purpose: the package imports without Mitsuba or the rest of mi_quadspot.

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from . import ies, ldt
from .ies import read_ies
from .ldt import read_ldt
from .lexer import PhotometryError, read_lines, shorten
from .table import Photometry, azimuth_images, azimuth_weights, fold_azimuth

__all__ = ["fold_azimuth", "azimuth_images", "azimuth_weights", "Photometry", "PhotometryError", "read",
           "read_ies", "read_ldt", "READERS", "Reader"]


@dataclass(frozen=True)
class Reader:
    """A photometric format: how to read it and how :func:`read` recognises it.

    ``parse(path, lines, encoding)`` → :class:`Photometry`; ``announced(lines)``: the content
    names the format (decides before the suffix); ``plausible(lines)``: the content fits a
    file whose suffix is unknown; ``expected``: what the error says such a file shows.
    """
    name: str
    parse: object
    announced: object
    plausible: object
    expected: str


#: The formats by file suffix (lower case), in the order :func:`read` tries their content.
READERS = {
    ".ies": Reader("IES LM-63", ies.parse, ies.announced, ies.plausible, ies.EXPECTED),
    ".ldt": Reader("EULUMDAT", ldt.parse, ldt.announced, ldt.plausible, ldt.EXPECTED),
}


def read(path) -> Photometry:
    """Read an IES (.ies) or EULUMDAT (.ldt) file.

    The content decides when it is unmistakable (an IESNA/IES: first line is
    IES), then the extension (case-insensitive: ``.ies``, ``.ldt``), then a
    TILT= line (IES; not before the extension, since a EULUMDAT text line such
    as the luminaire name may start with TILT=); a file with none of these is
    read as EULUMDAT if its third line is a symmetry indicator 0-4.
    """
    path = str(path)
    lines, encoding = read_lines(path)
    reader = next((r for r in READERS.values() if r.announced(lines)), None) \
        or READERS.get(Path(path).suffix.lower()) \
        or next((r for r in READERS.values() if r.plausible(lines)), None)
    if reader is None:
        raise PhotometryError(path, 1, " or ".join(r.expected for r in READERS.values()),
                              shorten(lines[0]) if lines else "an empty file")
    return reader.parse(path, lines, encoding)
