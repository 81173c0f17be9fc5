"""Text shared by the photometric formats: decoding, lines, numbers split off lazily, and the checks both formats make.

Every error is a :class:`PhotometryError` naming the file, a line that exists
in it, what was expected and what was found.
"""

# NumPy only on purpose: the package imports without Mitsuba or the rest of mi_quadspot.

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from .table import ANGLE_TOL, azimuth_mode

__all__ = ["PhotometryError", "read_text", "read_lines", "split_lines", "parse_number", "shorten",
           "integer_text", "Numbers", "tokenize", "check_block", "is_block", "check_increasing",
           "check_symmetry", "check_nonnegative", "check_finite_candela", "count_error"]

# float() alone accepts 'nan', 'inf', '1_000' and digits of other scripts
# ('\u0661\u0662', Arabic-Indic 12), none of which is a number in a photometric
# file; re.ASCII keeps \d to 0-9.
NUMBER_RE = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\Z", re.ASCII)

# Integers this long are written in messages as 1e+308, not as 309 digits.
LONGEST_INTEGER_TEXT = 15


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


def read_text(path):
    if not str(path).strip():
        # Path('') is the current folder: reading it would report "Is a directory: '.'".
        raise FileNotFoundError("the photometric file name is empty: name an .ies or .ldt file")
    if Path(path).is_dir():
        raise IsADirectoryError(f"'{path}' is a folder, not a photometric (.ies or .ldt) file")
    data = Path(path).read_bytes()
    utf16 = utf16_codec(data)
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


def utf16_codec(data):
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


def integer_text(n):
    """An integer for a message: its digits, or ``1e+308`` style when they would be too many."""
    text = str(abs(n))
    sign = "-" if n < 0 else ""
    if len(text) <= LONGEST_INTEGER_TEXT:
        return sign + text
    # Not float(n): a product of two counts of 1e308 has no float.
    mantissa = (text[0] + "." + text[1:6]).rstrip("0").rstrip(".")
    return f"{sign}{mantissa}e+{len(text) - 1}"


def read_lines(path):
    """(lines, encoding) of a file."""
    text, encoding = read_text(path)
    return split_lines(text), encoding


def split_lines(text):
    # Not str.splitlines: it also breaks at \x85, \x1c-\x1e and \x0b/\x0c,
    # which appear in Latin-1 text and would shift every line number.
    lines = re.split(r"\r\n|\r|\n", text)
    if lines and lines[-1] == "":
        lines.pop()
    return lines


def parse_number(token):
    if not NUMBER_RE.match(token):
        return None
    value = float(token)
    return value if math.isfinite(value) else None


def shorten(text, limit=60):
    text = text.strip()
    return repr(text if len(text) <= limit else text[: limit - 3] + "...")


class Numbers:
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
        value = parse_number(text)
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


def tokenize(path, lines, first, token_re, decimal_comma=False):
    """Tokens (matches of the format's ``token_re``) of lines[first:] tagged with their 1-based
    line, split off lazily (:class:`Numbers`)."""

    def source():
        for index in range(first, len(lines)):
            for match in token_re.finditer(lines[index]):
                text = match.group()
                yield (text.replace(",", ".") if decimal_comma else text), index + 1
    return Numbers(path, source(), max(len(lines), 1))


def check_block(path, tokens, expected, what_of):
    """Numbers of a block of tokens; what_of(k) describes slot k.

    Non-numbers are reported before any count mismatch so that the message
    points at the offending token rather than at a count.
    """
    values = []
    for k, (text, line) in enumerate(tokens):
        value = parse_number(text)
        if value is None:
            slot = what_of(k) if k < expected else "no more data after the announced table"
            raise PhotometryError(path, line, f"a number ({slot})", repr(text))
        values.append(value)
    return np.array(values, dtype=float)


def is_block(tokens, count):
    """Whether ``tokens`` are exactly ``count`` numbers."""
    return len(tokens) == count and all(parse_number(text) is not None for text, _ in tokens)


def check_increasing(path, values, lines, what, lo, hi):
    """The angles ``values``, increasing within [lo, hi] degrees; returns them as an array.

    An angle up to ``ANGLE_TOL`` outside the range (-0.0005 for 0, written
    rounded) is accepted and set to the limit, so that what this reader accepts
    every later range check (``Photometry``, ``Measured``) accepts too: one tolerance.
    """
    values = np.array(values, dtype=float)
    for k, value in enumerate(values):
        if not lo - ANGLE_TOL <= value <= hi + ANGLE_TOL:
            raise PhotometryError(path, lines[k], f"{what} {k + 1} of {len(values)} "
                                  f"between {lo:g} and {hi:g} degrees", f"{value:g}")
        values[k] = value = min(max(value, lo), hi)
        if k and value <= values[k - 1]:
            raise PhotometryError(path, lines[k],
                                  f"{what}s increasing: {what} {k + 1} of {len(values)} "
                                  f"greater than the previous one, {values[k - 1]:g}",
                                  f"{values[k]:g}")
    return values


def check_symmetry(path, h, lines, what):
    if azimuth_mode(h) is None:
        raise PhotometryError(
            path, lines[-1],
            f"{what}s covering one plane, 0-90 (quadrant symmetry), 0-180 (bilateral), "
            "90-270 (bilateral about C90-C270) or 0 to more than 180 (no symmetry)",
            f"{h[0]:g} to {h[-1]:g}")


def check_nonnegative(path, table, lines, what):
    flat = table.ravel()
    bad = np.flatnonzero(flat < 0)
    if bad.size:
        k = int(bad[0])
        raise PhotometryError(path, lines[k], f"a {what} >= 0", f"{flat[k]:g}")


def check_finite_candela(path, table, factor, lines, what, factor_source):
    """PhotometryError at the first value whose product with ``factor`` is not a float64 number."""
    with np.errstate(over="ignore", invalid="ignore"):
        product = table.ravel() * factor
    bad = np.flatnonzero(~np.isfinite(product))
    if not math.isfinite(factor) or bad.size:
        k = int(bad[0]) if bad.size else 0
        raise PhotometryError(path, lines[k], f"a {what} that stays finite times {factor_source} "
                              f"({factor:g})", f"{table.ravel()[k]:g}, which gives {product[k]:g}")


def count_error(path, rest, found, expected, count_line, breakdown, source, note=None,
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
        where = (f"{total}" if total is not None else f"more than {integer_text(expected)}") \
            + ", the first extra one here"
    first_line = rest[0][1] if rest else None
    span = f" from line {first_line}" if first_line else ""
    announced = f", as announced by {source} on line {count_line}" if source else ""
    raise PhotometryError(
        path, line if line is not None else count_line,
        f"{integer_text(expected)} numbers{span} ({breakdown}{announced})", where, note)
