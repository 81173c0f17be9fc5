"""Strict readers for IES LM-63 and EULUMDAT photometric files: candela tables and interpolation."""

# Pure Python + numpy on purpose: this module must import without mitsuba or
# the rest of the package, so it imports nothing from mi_quadspot.

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["fold_azimuth", "azimuth_images", "azimuth_weights", "Photometry", "PhotometryError", "read", "read_ies", "read_ldt"]

# Angles in files are written with a few decimals; a smaller tolerance would
# reject '33.333' style C-planes, a larger one could merge distinct planes.
_ANGLE_TOL = 1e-3

# float() alone accepts 'nan', 'inf', '1_000' and digits of other scripts
# ('\u0661\u0662', Arabic-Indic 12), none of which is a number in a photometric
# file; re.ASCII keeps \d to 0-9.
_NUMBER_RE = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\Z", re.ASCII)

# Integers this long are written in messages as 1e+308, not as 309 digits.
_LONGEST_INTEGER_TEXT = 15

# Ctrl-Z and NUL pad the end of files written by old DOS tools.
_IES_SEPARATORS = re.compile(r"[\s,\x1a\x00]+")
_LDT_SEPARATORS = re.compile(r"[\s\x1a\x00]+")
#: The tokens between each format's separators.
_TOKENS = {_IES_SEPARATORS: re.compile(r"[^\s,\x1a\x00]+"), _LDT_SEPARATORS: re.compile(r"[^\s\x1a\x00]+")}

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


class PhotometryError(ValueError):
    """A photometric file that does not follow its format.

    The message names the file, the 1-based line number and what was
    expected versus what was found; the parts are kept as attributes.
    """

    def __init__(self, path, line, expected, found, note=None):
        self.path = str(path)
        self.line = line
        self.expected = expected
        self.found = found
        message = f"{self.path}, line {line}: expected {expected}, found {found}"
        if note:
            message += f" ({note})"
        super().__init__(message)


@dataclass(frozen=True, eq=False)
class Photometry:
    """A type C luminous intensity table read from an IES or EULUMDAT file.

    ``candela[i, j]`` is the intensity in candela in the horizontal plane
    (C-plane) ``horizontal_angles[i]`` at the vertical angle (gamma)
    ``vertical_angles[j]``, measured from the nadir, i.e. the beam axis of a
    downlight. For IES files the values are the file's numbers times
    ``candela_multiplier`` times ``ballast_factor`` and, in the 1986, 1991 and
    1995 formats only, times ``ballast_lamp_factor`` (LM-63 defines all three
    as multipliers of the candela values). For EULUMDAT files they are the
    file's cd/klm values times the conversion factor of line 24
    (``candela_multiplier``) times the total lamp flux of lamp set 1 over
    1000: cd = cd_per_klm * conversion_factor * total_lamp_lumens / 1000.
    A tilt table (``TILT=INCLUDE``) is kept in ``tilt`` but not applied,
    because it depends on how the luminaire is mounted.

    ``eq=False``: comparing arrays field by field has no single truth value.
    """

    path: str
    format: str
    keywords: dict
    vertical_angles: np.ndarray
    horizontal_angles: np.ndarray
    candela: np.ndarray
    lumens_per_lamp: float | None
    n_lamps: int
    candela_multiplier: float
    tilt: tuple | None
    ballast_factor: float = 1.0
    ballast_lamp_factor: float | None = None
    input_watts: float | None = None
    units_type: int | None = None
    width: float | None = None
    length: float | None = None
    height: float | None = None
    tilt_geometry: int | None = None
    encoding: str = "utf-8"
    _symmetry: str = field(default="", init=False, repr=False)

    def __post_init__(self):
        v = _frozen_array(self.vertical_angles)
        h = _frozen_array(self.horizontal_angles)
        c = _frozen_array(self.candela)
        if v.ndim != 1 or h.ndim != 1 or c.shape != (h.size, v.size) or v.size == 0:
            raise ValueError(
                f"candela must have shape (n_horizontal, n_vertical) = ({h.size}, {v.size}), "
                f"got {c.shape}"
            )
        if np.any(np.diff(v) <= 0) or np.any(np.diff(h) <= 0):
            raise ValueError("vertical and horizontal angles must be strictly increasing")
        if not (v[0] >= 0.0 and v[-1] <= 180.0):
            # Exact: the readers accept angles up to _ANGLE_TOL outside and set them to the limit.
            raise ValueError(f"{self.path}: vertical angles {v[0]:g}..{v[-1]:g} degrees leave "
                             f"the range 0..180")
        object.__setattr__(self, "vertical_angles", v)
        object.__setattr__(self, "horizontal_angles", h)
        object.__setattr__(self, "candela", c)
        if self.tilt is not None:
            angles, factors = self.tilt
            object.__setattr__(self, "tilt", (_frozen_array(angles), _frozen_array(factors)))
        mode = _azimuth_mode(h)
        if mode is None:
            raise ValueError(f"horizontal angles {h[0]:g}..{h[-1]:g} imply no known symmetry")
        object.__setattr__(self, "_symmetry", mode)

    @property
    def symmetry(self) -> str:
        """Lateral symmetry implied by the horizontal angles.

        'rotational' (one plane), 'quadrant' (0-90), 'bilateral' (0-180,
        mirror about the C0-C180 plane), 'bilateral_90_270' (90-270, mirror
        about the C90-C270 plane, allowed by LM-63-1995) or 'full' (first
        angle 0, last above 180 and at most 360; periodic in 360 degrees).
        """
        return self._symmetry

    def _azimuth_grid(self):
        """Horizontal angles and rows to interpolate over after folding."""
        h, c = self.horizontal_angles, self.candela
        if self._symmetry == "full" and h[-1] < 360.0 - _ANGLE_TOL:
            # The gap between the last plane and 360 closes on the 0 plane.
            h = np.append(h, h[0] + 360.0)
            c = np.vstack([c, c[:1]])
        return h, c

    def unfolded_planes(self):
        """C angles (degrees) over 0..360 and the table in them, unfolded by the symmetry.

        The nodes are every image of a measured plane under the symmetry
        (:func:`azimuth_images`) plus 0 and 360, so the interpolant of
        :meth:`intensity` (linear in the folded angle) is linear between
        consecutive nodes.  Returns → (angles, candela (n_phi, n_theta)).
        """
        h = azimuth_images(self._symmetry, self.horizontal_angles)
        h = np.concatenate([h[(h >= 0) & (h <= 360)], [0.0, 360.0]])
        h = np.unique(np.round(h, 9))
        v = self.vertical_angles
        return h, self.intensity(v[None, :], h[:, None])

    def intensity(self, theta_deg, phi_deg=None) -> np.ndarray:
        """Bilinearly interpolated intensity in candela.

        ``theta_deg`` is the vertical angle (from the nadir), ``phi_deg`` the
        horizontal angle (C-plane); both broadcast. ``phi_deg=None`` means the
        C0 plane. Azimuths are folded with the symmetry the horizontal angles
        imply (see ``symmetry``) and are periodic in 360 degrees. Directions
        outside the measured vertical range give 0; NaN inputs give NaN.
        """
        theta = np.asarray(theta_deg, dtype=float)
        phi = np.zeros_like(theta) if phi_deg is None else np.asarray(phi_deg, dtype=float)
        theta, phi = np.broadcast_arrays(theta, phi)
        v = self.vertical_angles
        nan = np.isnan(theta) | np.isnan(phi)
        inside = (theta >= v[0]) & (theta <= v[-1])
        t = np.where(inside, theta, v[0])
        i0, i1, wv = _bracket(v, t)
        if self._symmetry == "rotational":
            row = self.candela[0]
            value = (1.0 - wv) * row[i0] + wv * row[i1]
        else:
            h, c = self._azimuth_grid()
            p = np.where(nan, h[0], fold_azimuth(self._symmetry, np.where(nan, 0.0, phi)))
            j0, j1, wh = _bracket(h, p)
            low = (1.0 - wv) * c[j0, i0] + wv * c[j0, i1]
            high = (1.0 - wv) * c[j1, i0] + wv * c[j1, i1]
            value = (1.0 - wh) * low + wh * high
        value = np.where(inside, value, 0.0)
        return np.where(nan, np.nan, value)

    def axial_profile(self) -> tuple[np.ndarray, np.ndarray]:
        """(vertical angles, intensity averaged over azimuth) in (deg, cd).

        The average is the exact azimuthal mean of the interpolant used by
        ``intensity`` (trapezoid weights over the measured planes, including
        the wrap to 360 for full sets), so unequal plane spacing and a
        duplicated 360 plane do not bias it; for equally spaced full sets it
        is the plain mean over the planes.
        """
        theta = self.vertical_angles.copy()
        if self._symmetry == "rotational":
            return theta, self.candela[0].copy()
        h, c = self._azimuth_grid()
        return theta, azimuth_weights(h) @ c


def fold_azimuth(symmetry, phi):
    """Map any C angle (degrees) into the measured range of a table of the given symmetry.

    The inverse is :func:`azimuth_images`; ``Photometry.symmetry`` names the symmetries.
    """
    p = np.mod(phi, 360.0)
    if symmetry == "quadrant":
        p = np.where(p > 180.0, 360.0 - p, p)
        p = np.where(p > 90.0, 180.0 - p, p)
    elif symmetry == "bilateral":
        p = np.where(p > 180.0, 360.0 - p, p)
    elif symmetry == "bilateral_90_270":
        p = np.where(p < 90.0, 180.0 - p, p)
        p = np.where(p > 270.0, 540.0 - p, p)
    return p


#: C-plane images over 0..360 of measured planes ``h`` under each symmetry (:func:`fold_azimuth`
#: maps every image back onto its plane).
_IMAGES = {
    "rotational": lambda h: np.zeros(0),
    "quadrant": lambda h: np.concatenate([h, 180 - h, 180 + h, 360 - h]),
    "bilateral": lambda h: np.concatenate([h, 360 - h]),
    "bilateral_90_270": lambda h: np.concatenate([h, 180 - h, 540 - h]),
    "full": lambda h: h,
}


def azimuth_images(symmetry, h):
    """Every C angle (degrees) whose fold (:func:`fold_azimuth`) is one of the measured planes ``h``."""
    return _IMAGES[symmetry](np.asarray(h, dtype=float))


def azimuth_weights(h):
    """Trapezoid weights over increasing C angles ``h``, summing to 1: the exact azimuthal mean
    of a function linear between the planes."""
    h = np.asarray(h, dtype=float)
    dh = np.diff(h)
    weights = np.zeros(h.size)
    weights[:-1] += dh / 2.0
    weights[1:] += dh / 2.0
    return weights / (h[-1] - h[0])


def _frozen_array(a):
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


def _bracket(grid, x):
    """Lower index, upper index and upper weight of x in an increasing grid."""
    n = grid.size
    if n == 1:
        zero = np.zeros(np.shape(x), dtype=int)
        return zero, zero, np.zeros(np.shape(x))
    i0 = np.clip(np.searchsorted(grid, x, side="right") - 1, 0, n - 2)
    i1 = i0 + 1
    w = np.clip((x - grid[i0]) / (grid[i1] - grid[i0]), 0.0, 1.0)
    return i0, i1, w


def _close(a, b):
    return abs(a - b) <= _ANGLE_TOL


def _azimuth_mode(h):
    if h.size == 1:
        return "rotational"
    first, last = h[0], h[-1]
    if _close(first, 0.0):
        if _close(last, 90.0):
            return "quadrant"
        if _close(last, 180.0):
            return "bilateral"
        if 180.0 < last <= 360.0 + _ANGLE_TOL:
            return "full"
    if _close(first, 90.0) and _close(last, 270.0):
        return "bilateral_90_270"
    return None


# --------------------------------------------------------------------------
# Text handling shared by both formats


def _read_text(path):
    if not str(path).strip():
        # Path('') is the current folder: reading it would report "Is a directory: '.'".
        raise FileNotFoundError("the photometric file name is empty: name an .ies or .ldt file")
    if Path(path).is_dir():
        raise IsADirectoryError(f"'{path}' is a folder, not a photometric (.ies or .ldt) file")
    data = Path(path).read_bytes()
    utf16 = _utf16_codec(data)
    if utf16 is not None:
        # Windows tools save 'Unicode' text as UTF-16; read as Latin-1 its NUL bytes would
        # split every number.
        try:
            return data.decode(utf16), "utf-16"
        except UnicodeDecodeError as error:
            raise PhotometryError(path, 1, "text in ASCII, UTF-8, Latin-1 or UTF-16",
                                  f"UTF-16 ({utf16}) that does not decode: {error.reason} "
                                  f"at byte {error.start}") from None
    try:
        # utf-8-sig also drops a byte order mark written by Windows editors.
        return data.decode("utf-8-sig"), "utf-8"
    except UnicodeDecodeError:
        # Every byte decodes in Latin-1, which is what old files use for
        # characters like the degree sign (0xB0).
        return data.decode("latin-1"), "latin-1"


def _utf16_codec(data):
    """The UTF-16 codec of ``data`` by its byte order mark, or by NUL high bytes of ASCII text; else None."""
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        return "utf-16"
    head = data[:200]
    if len(head) >= 8 and len(head) % 2 == 0:
        even, odd = head[0::2], head[1::2]
        # ASCII in UTF-16: every other byte is NUL, the bytes between are not.
        if odd.count(0) == len(odd) and even.count(0) == 0:
            return "utf-16-le"
        if even.count(0) == len(even) and odd.count(0) == 0:
            return "utf-16-be"
    return None


def _integer_text(n):
    """An integer for a message: its digits, or ``1e+308`` style when they would be too many."""
    text = str(abs(n))
    sign = "-" if n < 0 else ""
    if len(text) <= _LONGEST_INTEGER_TEXT:
        return sign + text
    # Not float(n): a product of two counts of 1e308 has no float.
    mantissa = (text[0] + "." + text[1:6]).rstrip("0").rstrip(".")
    return f"{sign}{mantissa}e+{len(text) - 1}"


def _read_lines(path):
    """(lines, encoding) of a file."""
    text, encoding = _read_text(path)
    return _split_lines(text), encoding


def _split_lines(text):
    # Not str.splitlines: it also breaks at \x85, \x1c-\x1e and \x0b/\x0c,
    # which appear in Latin-1 text and would shift every line number.
    lines = re.split(r"\r\n|\r|\n", text)
    if lines and lines[-1] == "":
        lines.pop()
    return lines


def _parse_number(token):
    if not _NUMBER_RE.match(token):
        return None
    value = float(token)
    return value if math.isfinite(value) else None


def _shorten(text, limit=60):
    text = text.strip()
    return repr(text if len(text) <= limit else text[: limit - 3] + "...")


class _Numbers:
    """Numeric tokens of a file with the line each one came from, split off as they are needed.

    Lazily, so that a table followed by megabytes of extra numbers is refused at
    the first extra one without reading the rest.
    """

    def __init__(self, path, source, end_line):
        self.path = path
        self.tokens = []  # (text, line) split off so far
        self._source = source  # iterator over the remaining (text, line)
        self.exhausted = False
        self.pos = 0
        self.end_line = end_line

    def _fill(self, count):
        """Split off tokens until ``count`` are available from ``pos`` or the file ends."""
        while not self.exhausted and len(self.tokens) - self.pos < count:
            token = next(self._source, None)
            if token is None:
                self.exhausted = True
            else:
                self.tokens.append(token)

    def _error(self, expected, found, line=None, note=None):
        return PhotometryError(self.path, line if line is not None else self.end_line,
                               expected, found, note)

    def number(self, what, check=None, requirement=""):
        self._fill(1)
        if self.pos >= len(self.tokens):
            raise self._error(what, "end of file")
        text, line = self.tokens[self.pos]
        value = _parse_number(text)
        if value is None:
            raise self._error(f"a number ({what})", repr(text), line)
        if check is not None and not check(value):
            raise self._error(f"{what} {requirement}", repr(text), line)
        self.pos += 1
        return value, line

    def integer(self, what, check=None, requirement=""):
        value, line = self.number(what)
        if value != round(value):
            raise self._error(f"an integer ({what})", repr(self.tokens[self.pos - 1][0]), line)
        value = int(round(value))
        if check is not None and not check(value):
            raise self._error(f"{what} {requirement}", repr(self.tokens[self.pos - 1][0]), line)
        return value, line

    def rest(self, limit):
        """The next tokens, at most ``limit``; ``exhausted`` says whether the file ended before."""
        self._fill(limit)
        return self.tokens[self.pos:self.pos + limit]


def _tokenize(path, lines, first, separators, decimal_comma=False):
    """Tokens of lines[first:] tagged with their 1-based line, split off lazily (:class:`_Numbers`)."""
    token_re = _TOKENS[separators]

    def source():
        for index in range(first, len(lines)):
            for match in token_re.finditer(lines[index]):
                text = match.group()
                yield (text.replace(",", ".") if decimal_comma else text), index + 1
    return _Numbers(path, source(), max(len(lines), 1))


def _check_block(path, tokens, expected, what_of):
    """Numbers of a block of tokens; what_of(k) describes slot k.

    Non-numbers are reported before any count mismatch so that the message
    points at the offending token rather than at a count.
    """
    values = []
    for k, (text, line) in enumerate(tokens):
        value = _parse_number(text)
        if value is None:
            slot = what_of(k) if k < expected else "no more data after the announced table"
            raise PhotometryError(path, line, f"a number ({slot})", repr(text))
        values.append(value)
    return np.array(values, dtype=float)


def _is_block(tokens, count):
    """Whether ``tokens`` are exactly ``count`` numbers."""
    return len(tokens) == count and all(_parse_number(text) is not None for text, _ in tokens)


def _check_increasing(path, values, lines, what, lo, hi):
    """The angles ``values``, increasing within [lo, hi] degrees; returns them as an array.

    An angle up to ``_ANGLE_TOL`` outside the range (-0.0005 for 0, written
    rounded) is accepted and set to the limit, so that what this reader accepts
    every later range check (``Photometry``, ``Measured``) accepts too: one tolerance.
    """
    values = np.array(values, dtype=float)
    for k, value in enumerate(values):
        if not lo - _ANGLE_TOL <= value <= hi + _ANGLE_TOL:
            raise PhotometryError(path, lines[k], f"{what} {k + 1} of {len(values)} "
                                  f"between {lo:g} and {hi:g} degrees", f"{value:g}")
        values[k] = value = min(max(value, lo), hi)
        if k and value <= values[k - 1]:
            raise PhotometryError(path, lines[k],
                                  f"{what}s increasing: {what} {k + 1} of {len(values)} "
                                  f"greater than the previous one, {values[k - 1]:g}",
                                  f"{values[k]:g}")
    return values


def _check_symmetry(path, h, lines, what):
    if _azimuth_mode(h) is None:
        raise PhotometryError(
            path, lines[-1],
            f"{what}s covering one plane, 0-90 (quadrant symmetry), 0-180 (bilateral), "
            "90-270 (bilateral about C90-C270) or 0 to more than 180 (no symmetry)",
            f"{h[0]:g} to {h[-1]:g}")


# --------------------------------------------------------------------------
# IES LM-63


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
    return _read_ies(path, *_read_lines(path))


def _read_ies(path, lines, encoding):
    if not lines:
        raise PhotometryError(path, 1, "an IES LM-63 file", "an empty file")

    first = re.sub(r"\s+", "", lines[0]).upper()
    if first in _IES_VERSIONS:
        fmt = _IES_VERSIONS[first]
        header_start = 1
    elif first.startswith("IESNA") or first.startswith("IES:"):
        raise PhotometryError(path, 1, "a known format line (" + ", ".join(
            sorted(set(_IES_VERSIONS))) + ") or a 1986-style label", _shorten(lines[0]))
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
    numbers = _tokenize(path, lines, tilt_index + 1, _IES_SEPARATORS)

    tilt = None
    tilt_geometry = None
    if tilt_value.upper() == "INCLUDE":
        tilt_geometry, tilt = _ies_tilt_table(path, numbers)
    elif tilt_value.upper() != "NONE":
        raise PhotometryError(
            path, tilt_line, "TILT=NONE or TILT=INCLUDE",
            _shorten(lines[tilt_index]),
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
        of_v, of_h = _integer_text(nv), _integer_text(nh)
        if k < nv:
            return f"vertical angle {k + 1} of {of_v}"
        if k < nv + nh:
            return f"horizontal angle {k - nv + 1} of {of_h}"
        row, col = divmod(k - nv - nh, nv)
        return f"candela value {col + 1} of {of_v} in horizontal plane {row + 1} of {of_h}"

    values = _check_block(path, rest, expected, slot)
    if values.size != expected:
        _count_error(path, rest, values.size, expected, count_line,
                     f"{_integer_text(nv)} vertical angles + {_integer_text(nh)} horizontal angles "
                     f"+ {_integer_text(nv)}x{_integer_text(nh)} candela values", "the header")
    token_lines = [line for _, line in rest]
    vertical = values[:nv]
    horizontal = values[nv:nv + nh]
    raw = values[nv + nh:].reshape(nh, nv)
    vertical = _check_increasing(path, vertical, token_lines[:nv], "vertical angle", 0.0, 180.0)
    horizontal = _check_increasing(path, horizontal, token_lines[nv:nv + nh], "horizontal angle",
                                   0.0, 360.0)
    _check_symmetry(path, horizontal, token_lines[nv:nv + nh], "horizontal angle")
    _check_nonnegative(path, raw, token_lines[nv + nh:], "candela value")

    factor = multiplier * ballast * (ballast_lamp if ballast_lamp is not None else 1.0)
    _check_finite_candela(path, raw, factor, token_lines[nv + nh:], "candela value",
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
        tokens = [t for t in _IES_SEPARATORS.split(lines[index]) if t]
        if tokens and all(_parse_number(t) is not None for t in tokens):
            return PhotometryError(
                path, index + 1,
                "a 'TILT=NONE', 'TILT=INCLUDE' or 'TILT=<file>' line "
                "before the photometric numbers",
                _shorten(lines[index]), "no TILT line in the file")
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
    angles = _check_increasing(path, angles, angle_lines, "tilt angle", 0.0, 180.0)
    return geometry, (angles, np.array(factors))


def _check_nonnegative(path, table, lines, what):
    flat = table.ravel()
    bad = np.flatnonzero(flat < 0)
    if bad.size:
        k = int(bad[0])
        raise PhotometryError(path, lines[k], f"a {what} >= 0", f"{flat[k]:g}")


def _check_finite_candela(path, table, factor, lines, what, factor_source):
    """PhotometryError at the first value whose product with ``factor`` is not a float64 number."""
    with np.errstate(over="ignore", invalid="ignore"):
        product = table.ravel() * factor
    bad = np.flatnonzero(~np.isfinite(product))
    if not math.isfinite(factor) or bad.size:
        k = int(bad[0]) if bad.size else 0
        raise PhotometryError(path, lines[k], f"a {what} that stays finite times {factor_source} "
                              f"({factor:g})", f"{table.ravel()[k]:g}, which gives {product[k]:g}")


def _count_error(path, rest, found, expected, count_line, breakdown, source, note=None,
                 total=None):
    """The error for a block of ``found`` numbers where ``expected`` were announced.

    ``rest`` holds the block's tokens up to the first extra one: reading stops
    there, so the count of a longer block is known only where the caller
    counted it (``total``).
    """
    if found < expected:
        line = rest[-1][1] if rest else None
        where = f"only {found} before the end of the file"
    else:
        line = rest[expected][1]
        where = (f"{total}" if total is not None else f"more than {_integer_text(expected)}") \
            + ", the first extra one here"
    first_line = rest[0][1] if rest else None
    span = f" from line {first_line}" if first_line else ""
    announced = f", as announced by {source} on line {count_line}" if source else ""
    raise PhotometryError(
        path, line if line is not None else count_line,
        f"{_integer_text(expected)} numbers{span} ({breakdown}{announced})", where, note)


# --------------------------------------------------------------------------
# EULUMDAT

_LDT_HEADER = [
    # (line, keyword, kind) with kind 's' text, 'f' number, 'i' integer
    (1, "company", "s"), (2, "Ityp", "i"), (3, "Isym", "i"), (4, "Mc", "i"),
    (5, "Dc", "f"), (6, "Ng", "i"), (7, "Dg", "f"), (8, "report_number", "s"),
    (9, "luminaire_name", "s"), (10, "luminaire_number", "s"), (11, "file_name", "s"),
    (12, "date_user", "s"), (13, "length_mm", "f"), (14, "width_mm", "f"),
    (15, "height_mm", "f"), (16, "luminous_length_mm", "f"), (17, "luminous_width_mm", "f"),
    (18, "luminous_height_c0_mm", "f"), (19, "luminous_height_c90_mm", "f"),
    (20, "luminous_height_c180_mm", "f"), (21, "luminous_height_c270_mm", "f"),
    (22, "DFF_percent", "f"), (23, "LORL_percent", "f"), (24, "conversion_factor", "f"),
    (25, "tilt_deg", "f"), (26, "n_lamp_sets", "i"),
]
_LDT_LAMP = [("number", "i"), ("type", "s"), ("flux_lm", "f"), ("color", "s"),
             ("cri", "s"), ("watts", "f")]
_LDT_SYMMETRY = {0: "no symmetry", 1: "symmetry about the vertical axis",
                 2: "symmetry to plane C0-C180", 3: "symmetry to plane C90-C270",
                 4: "symmetry to planes C0-C180 and C90-C270"}


def read_ldt(path) -> Photometry:
    """Read a EULUMDAT (.ldt) file and expand its symmetry to all Mc C-planes.

    Lines 1-26 are the fixed header, then 6 lines per lamp set (number of
    lamps, type, total flux in lm, colour, colour rendering, watts), then 10
    direct ratios, Mc C angles, Ng gamma angles and the stored intensities in
    cd/klm. Which C-planes are stored follows the symmetry indicator Isym
    (1-based plane indices Mc1..Mc2): 0 all (1..Mc); 1 one plane (1..1);
    2 C0-C180 (1..Mc/2+1); 3 C90-C270 (Mc/4+1..3Mc/4+1); 4 C0-C90
    (1..Mc/4+1). Mirror images of the stored planes fill the remaining Mc
    planes, so ``horizontal_angles`` is the file's full list of C angles.

    Intensities become candela as cd = cd_per_klm * conversion_factor *
    flux / 1000 with the total lamp flux of lamp set 1 (line 26c), the set
    the distribution is given for. A negative number of lamps (the DIAL
    convention for absolute photometry) gives ``lumens_per_lamp=None``;
    otherwise lumens_per_lamp = flux / number of lamps. Decimal commas are
    accepted in every numeric field; values in the numeric blocks may also
    share a line, separated by whitespace.
    """
    path = str(path)
    return _read_ldt(path, *_read_lines(path))


def _read_ldt(path, lines, encoding):
    def field_text(line, what):
        if not lines:
            raise PhotometryError(path, 1, "a EULUMDAT file", "an empty file")
        if line > len(lines):
            raise PhotometryError(path, len(lines), f"line {line} ({what})", "end of file",
                                  "EULUMDAT has a fixed line layout")
        return lines[line - 1].strip()

    def field_number(line, what, integer=False, check=None, requirement=""):
        raw = field_text(line, what)
        value = _parse_number(raw.replace(",", "."))
        kind = "an integer" if integer else "a number"
        if value is None:
            raise PhotometryError(path, line, f"{kind} ({what})",
                                  _shorten(raw) if raw else "an empty line")
        if integer:
            if value != round(value):
                raise PhotometryError(path, line, f"{kind} ({what})", _shorten(raw))
            value = int(round(value))
        if check is not None and not check(value):
            raise PhotometryError(path, line, f"{what} {requirement}", _shorten(raw))
        return value

    checks = {
        "Ityp": (lambda x: 0 <= x <= 3, "0, 1, 2 or 3"),
        "Isym": (lambda x: 0 <= x <= 4, "0, 1, 2, 3 or 4"),
        "Mc": (lambda x: x >= 1, ">= 1"), "Ng": (lambda x: x >= 1, ">= 1"),
        "Dc": (lambda x: x >= 0, ">= 0"), "Dg": (lambda x: x >= 0, ">= 0"),
        "conversion_factor": (lambda x: x > 0, "> 0"),
        "n_lamp_sets": (lambda x: x >= 1, ">= 1 (the cd/klm values need a lamp flux)"),
    }
    keywords = {}
    header = {}
    for line, key, kind in _LDT_HEADER:
        what = f"{key} on EULUMDAT line {line}"
        keywords[key] = field_text(line, what)
        if kind != "s":
            check, requirement = checks.get(key, (None, ""))
            header[key] = field_number(line, what, kind == "i", check, requirement)

    n_sets = header["n_lamp_sets"]
    lamps = []
    line = 27
    for s in range(1, n_sets + 1):
        lamp = {}
        for name, kind in _LDT_LAMP:
            key = f"lamp_set_{s}_{name}"
            what = f"{key} (lamp set {s} of {n_sets})"
            keywords[key] = field_text(line, what)
            if kind == "i":
                lamp[name] = field_number(line, what, True, lambda x: x != 0, "!= 0")
            elif kind == "f":
                check = (lambda x: x > 0) if name == "flux_lm" else None
                lamp[name] = field_number(line, what, False, check, "> 0")
            line += 1
        lamps.append(lamp)

    isym, mc, ng = header["Isym"], header["Mc"], header["Ng"]
    first, last = _ldt_stored_range(path, isym, mc)
    n_stored = last - first + 1
    data_start = line
    numbers = _tokenize(path, lines, data_start - 1, _LDT_SEPARATORS, decimal_comma=True)
    expected = 10 + mc + ng + n_stored * ng
    rest = numbers.rest(expected + 1)  # one more: an extra number is an error

    def slot(k):
        of_mc, of_ng = _integer_text(mc), _integer_text(ng)
        if k < 10:
            return f"direct ratio {k + 1} of 10"
        if k < 10 + mc:
            return f"C angle {k - 9} of {of_mc}"
        if k < 10 + mc + ng:
            return f"gamma angle {k - 9 - mc} of {of_ng}"
        plane, g = divmod(k - 10 - mc - ng, ng)
        return (f"intensity {g + 1} of {of_ng} in stored C-plane {plane + 1} of "
                f"{_integer_text(n_stored)}")

    values = _check_block(path, rest, expected, slot)
    if values.size != expected:
        note = total = None
        every_plane = 10 + mc + ng + mc * ng  # what a file that ignores Isym holds
        if isym != 0 and values.size > expected and _is_block(numbers.rest(every_plane + 1),
                                                              every_plane):
            note = f"that is the count for all {mc} planes: the file seems to ignore Isym={isym}"
            total = every_plane
        mc_text, ng_text = _integer_text(mc), _integer_text(ng)
        _count_error(path, rest, values.size, expected, 3,
                     f"10 direct ratios + {mc_text} C angles + {ng_text} gamma angles + "
                     f"{_integer_text(n_stored)}x{ng_text} intensities for Isym={isym} "
                     f"({_LDT_SYMMETRY[isym]}), Isym on line 3, Mc={mc_text} on line 4, "
                     f"Ng={ng_text} on line 6", None, note, total)
    token_lines = [ln for _, ln in rest]
    keywords["direct_ratios"] = " ".join(f"{x:g}" for x in values[:10])
    c_angles = values[10:10 + mc]
    c_lines = token_lines[10:10 + mc]
    gamma = values[10 + mc:10 + mc + ng]
    g_lines = token_lines[10 + mc:10 + mc + ng]
    stored = values[10 + mc + ng:].reshape(n_stored, ng)
    c_angles = _check_increasing(path, c_angles, c_lines, "C angle", 0.0, 360.0)
    gamma = _check_increasing(path, gamma, g_lines, "gamma angle", 0.0, 180.0)
    _check_nonnegative(path, stored, token_lines[10 + mc + ng:], "luminous intensity")

    stored_angles = c_angles[first:last + 1]
    _ldt_check_stored_range(path, isym, c_angles, c_lines, first, last)
    rows = []
    for k, c in enumerate(c_angles):
        folded = _ldt_fold(isym, c, stored_angles)
        match = np.flatnonzero(np.abs(stored_angles - folded) <= _ANGLE_TOL)
        if match.size == 0:
            raise PhotometryError(
                path, c_lines[k],
                f"the mirror image C{folded:g} of C{c:g} among the stored C-planes "
                f"{stored_angles.min():g}-{stored_angles.max():g} (Isym={isym})",
                "no such plane")
        rows.append(stored[match[0]])
    expanded = np.array(rows)
    _check_symmetry(path, c_angles, c_lines, "C angle")

    flux = lamps[0]["flux_lm"]
    count = lamps[0]["number"]
    conversion = header["conversion_factor"]
    with np.errstate(over="ignore"):
        factor = np.float64(conversion) * flux / 1000.0
    if not np.isfinite(factor):
        raise PhotometryError(path, 24, "a conversion factor whose product with the lamp flux "
                              "(line 29) / 1000 is finite", f"{conversion:g} x {flux:g} / 1000 = inf")
    _check_finite_candela(path, stored, factor, token_lines[10 + mc + ng:],
                          "luminous intensity", "the conversion factor (line 24) times the lamp "
                          "flux (line 29) / 1000")
    return Photometry(
        path=path, format="EULUMDAT", keywords=keywords,
        vertical_angles=gamma, horizontal_angles=c_angles,
        candela=expanded * factor,
        lumens_per_lamp=flux / count if count > 0 else None, n_lamps=abs(count),
        candela_multiplier=conversion, tilt=None, input_watts=lamps[0]["watts"],
        encoding=encoding)


def _ldt_stored_range(path, isym, mc):
    """0-based first and last index of the stored C-planes (Mc1-1, Mc2-1)."""
    if isym == 0:
        return 0, mc - 1
    if isym == 1:
        return 0, 0
    divisor = 2 if isym == 2 else 4
    if mc % divisor:
        raise PhotometryError(path, 4, f"Mc divisible by {divisor} for Isym={isym} "
                              f"({_LDT_SYMMETRY[isym]})", f"Mc={_integer_text(mc)}")
    if isym == 2:
        return 0, mc // 2
    if isym == 3:
        return mc // 4, 3 * mc // 4
    return 0, mc // 4


def _ldt_check_stored_range(path, isym, c, lines, first, last):
    wanted = {2: (0.0, 180.0), 3: (90.0, 270.0), 4: (0.0, 90.0)}.get(isym)
    if wanted is None:
        return
    for index, angle in zip((first, last), wanted):
        if not _close(c[index], angle):
            raise PhotometryError(path, lines[index],
                                  f"C angle {index + 1} of {len(c)} to be {angle:g} "
                                  f"(a stored-plane limit for Isym={isym})", f"{c[index]:g}")
    if not _close(c[0], 0.0):
        raise PhotometryError(path, lines[0], "the first C angle to be 0", f"{c[0]:g}")


#: EULUMDAT's symmetry indicator Isym -> the symmetry of ``Photometry.symmetry``.
_LDT_SYMMETRY_NAMES = {0: "full", 1: "rotational", 2: "bilateral", 3: "bilateral_90_270", 4: "quadrant"}


def _ldt_fold(isym, c, stored_angles):
    """The stored C-plane that holds plane ``c``: itself (all stored), the one plane, or its fold."""
    if isym == 0:
        return c
    if isym == 1:
        return stored_angles[0]
    return float(fold_azimuth(_LDT_SYMMETRY_NAMES[isym], c))


# --------------------------------------------------------------------------
# Dispatch


def read(path) -> Photometry:
    """Read an IES (.ies) or EULUMDAT (.ldt) file.

    The content decides when it is unmistakable (an IESNA/IES: first line is
    IES), then the extension (case-insensitive: ``.ies``, ``.ldt``), then a
    TILT= line (IES; not before the extension, since a EULUMDAT text line such
    as the luminaire name may start with TILT=); a file with none of these is
    read as EULUMDAT if its third line is a symmetry indicator 0-4.
    """
    path = str(path)
    suffix = Path(path).suffix.lower()
    lines, encoding = _read_lines(path)
    head = re.sub(r"\s+", "", lines[0]).upper() if lines else ""
    looks_ies = head.startswith("IESNA") or head.startswith("IES:")
    if looks_ies or suffix == ".ies":
        return _read_ies(path, lines, encoding)
    if suffix == ".ldt":
        # Before the TILT= test: EULUMDAT's free text lines (the luminaire name) may hold one.
        return _read_ldt(path, lines, encoding)
    if any(_TILT_RE.match(x) for x in lines):
        return _read_ies(path, lines, encoding)
    if len(lines) >= 26 and lines[2].strip() in ("0", "1", "2", "3", "4"):
        return _read_ldt(path, lines, encoding)
    raise PhotometryError(path, 1, "an IES LM-63 file (IESNA line or TILT= line) or a "
                          "EULUMDAT file (.ldt, symmetry indicator 0-4 on line 3)",
                          _shorten(lines[0]) if lines else "an empty file")
