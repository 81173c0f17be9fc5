"""IES LM-63 (1986 without an IESNA line, IESNA91, 1995, 2002, 2019): the reader of ``.ies`` files."""

# NumPy only on purpose: the package imports without Mitsuba or the rest of mi_quadspot.

from __future__ import annotations

import re

import numpy as np

from .lexer import (PhotometryError, check_block, check_finite_candela, check_increasing, check_nonnegative,
                    check_symmetry, count_error, integer_text, parse_number, read_lines, shorten, tokenize)
from .table import Photometry

__all__ = ["read_ies", "parse", "announced", "plausible", "EXPECTED"]

# Ctrl-Z and NUL pad the end of files written by old DOS tools.
SEPARATORS = re.compile(r"[\s,\x1a\x00]+")
#: The tokens between the separators.
TOKEN = re.compile(r"[^\s,\x1a\x00]+")

_KEYWORD_RE = re.compile(r"^\s*\[([^\]]*)\]\s*(.*?)\s*$")
_TILT_RE = re.compile(r"^\s*TILT\s*=\s*(.*?)\s*$", re.IGNORECASE)

# First line (whitespace removed, upper case) -> format name.
_IES_VERSIONS = {
    "IESNA:LM-63-1986": "IES 1986",
    "IESNA91": "IESNA91",
    "IESNA:LM-63-1991": "IESNA91",
    "IESNA:LM-63-1995": "IES LM-63-1995",
    "IESNA:LM-63-2002": "IES LM-63-2002",
    "IES:LM-63-2019": "IES LM-63-2019",
    "IESNA:LM-63-2019": "IES LM-63-2019",
}
# Formats whose second number on the line after the ten header numbers is the
# ballast-lamp photometric factor; LM-63-2002 made it 'future use' and
# LM-63-2019 the 'file generation type', neither of which scales intensities.
_BALLAST_LAMP_FORMATS = ("IES 1986", "IESNA91", "IES LM-63-1995")


def read_ies(path) -> Photometry:
    """Read an IES LM-63 file (1986 without an IESNA line, IESNA91, 1995, 2002, 2019).

    Only type C photometry (photometric type 1) is supported. TILT=NONE and
    TILT=INCLUDE are read; TILT=<filename> is refused. Keyword lines
    ``[KEY] value`` become ``keywords[KEY]``; ``[MORE]`` lines and repeated
    keywords are appended to the previous value after a newline. Lines before
    TILT that are not keyword lines (the free labels of 1986 files) are
    joined under ``keywords['TEXT']``. Numbers after TILT may be separated by
    whitespace and/or commas and spread over any number of lines; their count
    must match the header exactly.
    """
    path = str(path)
    return parse(path, *read_lines(path))


def parse(path, lines, encoding):
    """:func:`read_ies` of a file whose ``lines`` (and their ``encoding``) are already read."""
    if not lines:
        raise PhotometryError(path, 1, "an IES LM-63 file", "an empty file")

    first = re.sub(r"\s+", "", lines[0]).upper()
    if first in _IES_VERSIONS:
        fmt = _IES_VERSIONS[first]
        header_start = 1
    elif announced(lines):
        raise PhotometryError(path, 1, "a known format line (" + ", ".join(
            sorted(set(_IES_VERSIONS))) + ") or a 1986-style label", shorten(lines[0]))
    else:
        fmt = "IES 1986"
        header_start = 0

    tilt_index = None
    for index in range(header_start, len(lines)):
        if _TILT_RE.match(lines[index]):
            tilt_index = index
            break
    if tilt_index is None:
        raise _missing_tilt(path, lines, header_start)

    keywords = _ies_keywords(lines[header_start:tilt_index])
    tilt_value = _TILT_RE.match(lines[tilt_index]).group(1)
    tilt_line = tilt_index + 1
    numbers = tokenize(path, lines, tilt_index + 1, TOKEN)

    tilt = None
    tilt_geometry = None
    if tilt_value.upper() == "INCLUDE":
        tilt_geometry, tilt = _ies_tilt_table(path, numbers)
    elif tilt_value.upper() != "NONE":
        raise PhotometryError(
            path, tilt_line, "TILT=NONE or TILT=INCLUDE",
            shorten(lines[tilt_index]),
            "TILT=<filename> refers to a separate tilt file, which is not supported"
            if tilt_value else "TILT= must name NONE, INCLUDE or a file")

    n_lamps, _ = numbers.integer("number of lamps", lambda x: x >= 1, ">= 1")
    lumens, _ = numbers.number(
        "lumens per lamp", lambda x: x > 0 or x == -1, "> 0, or -1 for absolute photometry")
    multiplier, multiplier_line = numbers.number("candela multiplier", lambda x: x > 0, "> 0")
    n_vertical, count_line = numbers.integer("number of vertical angles", lambda x: x >= 1, ">= 1")
    n_horizontal, _ = numbers.integer("number of horizontal angles", lambda x: x >= 1, ">= 1")
    ptype, ptype_line = numbers.integer("photometric type")
    if ptype != 1:
        names = {2: "type B (2)", 3: "type A (3)"}
        raise PhotometryError(
            path, ptype_line, "photometric type 1 (type C)",
            names.get(ptype, f"{ptype}"),
            "only type C photometry is supported" if ptype in names
            else "LM-63 defines 1 (C), 2 (B) and 3 (A)")
    units, _ = numbers.integer("units type", lambda x: x in (1, 2), "1 (feet) or 2 (meters)")
    width, _ = numbers.number("luminous opening width")
    length, _ = numbers.number("luminous opening length")
    height, _ = numbers.number("luminous opening height")
    ballast, _ = numbers.number("ballast factor", lambda x: x > 0, "> 0")
    second, _ = numbers.number("ballast-lamp photometric factor / future use")
    watts, _ = numbers.number("input watts")
    if fmt in _BALLAST_LAMP_FORMATS:
        if second <= 0:
            raise PhotometryError(path, numbers.tokens[numbers.pos - 2][1],
                                  "ballast-lamp photometric factor > 0", f"{second:g}")
        ballast_lamp = second
    else:
        ballast_lamp = None

    nv, nh = n_vertical, n_horizontal
    expected = nv + nh + nv * nh
    rest = numbers.rest(expected + 1)  # one more: an extra number is an error

    def slot(k):
        of_v, of_h = integer_text(nv), integer_text(nh)
        if k < nv:
            return f"vertical angle {k + 1} of {of_v}"
        if k < nv + nh:
            return f"horizontal angle {k - nv + 1} of {of_h}"
        row, col = divmod(k - nv - nh, nv)
        return f"candela value {col + 1} of {of_v} in horizontal plane {row + 1} of {of_h}"

    values = check_block(path, rest, expected, slot)
    if values.size != expected:
        count_error(path, rest, values.size, expected, count_line,
                     f"{integer_text(nv)} vertical angles + {integer_text(nh)} horizontal angles "
                     f"+ {integer_text(nv)}x{integer_text(nh)} candela values", "the header")
    token_lines = [line for _, line in rest]
    vertical = values[:nv]
    horizontal = values[nv:nv + nh]
    raw = values[nv + nh:].reshape(nh, nv)
    vertical = check_increasing(path, vertical, token_lines[:nv], "vertical angle", 0.0, 180.0)
    horizontal = check_increasing(path, horizontal, token_lines[nv:nv + nh], "horizontal angle",
                                   0.0, 360.0)
    check_symmetry(path, horizontal, token_lines[nv:nv + nh], "horizontal angle")
    check_nonnegative(path, raw, token_lines[nv + nh:], "candela value")

    factor = multiplier * ballast * (ballast_lamp if ballast_lamp is not None else 1.0)
    check_finite_candela(path, raw, factor, token_lines[nv + nh:], "candela value",
                          f"the candela multiplier (line {multiplier_line}) and ballast factors")
    return Photometry(
        path=path, format=fmt, keywords=keywords,
        vertical_angles=vertical, horizontal_angles=horizontal, candela=raw * factor,
        lumens_per_lamp=None if lumens == -1 else lumens, n_lamps=n_lamps,
        candela_multiplier=multiplier, tilt=tilt,
        ballast_factor=ballast, ballast_lamp_factor=ballast_lamp, input_watts=watts,
        units_type=units, width=width, length=length, height=height,
        tilt_geometry=tilt_geometry, encoding=encoding)


def _missing_tilt(path, lines, start):
    # Point at the first all-numeric line: that is where TILT should have been.
    for index in range(start, len(lines)):
        tokens = [t for t in SEPARATORS.split(lines[index]) if t]
        if tokens and all(parse_number(t) is not None for t in tokens):
            return PhotometryError(
                path, index + 1,
                "a 'TILT=NONE', 'TILT=INCLUDE' or 'TILT=<file>' line "
                "before the photometric numbers",
                shorten(lines[index]), "no TILT line in the file")
    return PhotometryError(
        path, len(lines), "a 'TILT=NONE', 'TILT=INCLUDE' or 'TILT=<file>' line",
        "end of file", "no TILT line in the file")


def _ies_keywords(lines):
    keywords = {}
    last = None
    for line in lines:
        match = _KEYWORD_RE.match(line)
        if match:
            key, value = match.group(1).strip().upper(), match.group(2)
            if key == "MORE" and last is not None:
                key = last
            if key in keywords:
                keywords[key] += "\n" + value
            else:
                keywords[key] = value
            last = key
        elif line.strip():
            previous = keywords.get("TEXT")
            keywords["TEXT"] = line.strip() if previous is None else previous + "\n" + line.strip()
    return keywords


def _ies_tilt_table(path, numbers):
    geometry, _ = numbers.integer("lamp-to-luminaire geometry of the tilt table",
                                  lambda x: x in (1, 2, 3), "1, 2 or 3")
    n_pairs, _ = numbers.integer("number of tilt angles", lambda x: x >= 1, ">= 1")
    angles, angle_lines = [], []
    for k in range(n_pairs):
        value, line = numbers.number(f"tilt angle {k + 1} of {n_pairs}")
        angles.append(value)
        angle_lines.append(line)
    factors = []
    for k in range(n_pairs):
        value, _ = numbers.number(f"tilt multiplying factor {k + 1} of {n_pairs}",
                                  lambda x: x >= 0, ">= 0")
        factors.append(value)
    angles = check_increasing(path, angles, angle_lines, "tilt angle", 0.0, 180.0)
    return geometry, (angles, np.array(factors))


# --------------------------------------------------------------------------
# Recognising the format (photometry.READERS)

#: What a file of this format shows, for the error naming every format.
EXPECTED = "an IES LM-63 file (IESNA line or TILT= line)"


def announced(lines):
    """Whether the first line names the format (``IESNA...`` or ``IES:...``): the content decides."""
    head = re.sub(r"\s+", "", lines[0]).upper() if lines else ""
    return head.startswith("IESNA") or head.startswith("IES:")


def plausible(lines):
    """Whether a file with no known suffix has a TILT= line (after the suffix: a EULUMDAT text line
    such as the luminaire name may start with TILT=)."""
    return any(_TILT_RE.match(x) for x in lines)
