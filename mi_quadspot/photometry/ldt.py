"""EULUMDAT (``.ldt``): the reader of EULUMDAT files."""

# NumPy only on purpose: the package imports without Mitsuba or the rest of mi_quadspot.

from __future__ import annotations

import re

import numpy as np

from .lexer import (PhotometryError, check_block, check_finite_candela, check_increasing, check_nonnegative,
                    check_symmetry, count_error, integer_text, is_block, parse_number, read_lines, shorten,
                    tokenize)
from .table import ANGLE_TOL, Photometry, angles_close, fold_azimuth

__all__ = ["read_ldt", "parse", "announced", "plausible", "EXPECTED"]

#: A token: what lies between whitespace, and the Ctrl-Z and NUL that pad the end of files written
#: by old DOS tools.
TOKEN = re.compile(r"[^\s\x1a\x00]+")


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
    return parse(path, *read_lines(path))


def parse(path, lines, encoding):
    """:func:`read_ldt` of a file whose ``lines`` (and their ``encoding``) are already read."""
    def field_text(line, what):
        if not lines:
            raise PhotometryError(path, 1, "a EULUMDAT file", "an empty file")
        if line > len(lines):
            raise PhotometryError(path, len(lines), f"line {line} ({what})", "end of file",
                                  "EULUMDAT has a fixed line layout")
        return lines[line - 1].strip()

    def field_number(line, what, integer=False, check=None, requirement=""):
        raw = field_text(line, what)
        value = parse_number(raw.replace(",", "."))
        kind = "an integer" if integer else "a number"
        if value is None:
            raise PhotometryError(path, line, f"{kind} ({what})",
                                  shorten(raw) if raw else "an empty line")
        if integer:
            if value != round(value):
                raise PhotometryError(path, line, f"{kind} ({what})", shorten(raw))
            value = int(round(value))
        if check is not None and not check(value):
            raise PhotometryError(path, line, f"{what} {requirement}", shorten(raw))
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
    numbers = tokenize(path, lines, data_start - 1, TOKEN, decimal_comma=True)
    expected = 10 + mc + ng + n_stored * ng
    rest = numbers.rest(expected + 1)  # one more: an extra number is an error

    def slot(k):
        of_mc, of_ng = integer_text(mc), integer_text(ng)
        if k < 10:
            return f"direct ratio {k + 1} of 10"
        if k < 10 + mc:
            return f"C angle {k - 9} of {of_mc}"
        if k < 10 + mc + ng:
            return f"gamma angle {k - 9 - mc} of {of_ng}"
        plane, g = divmod(k - 10 - mc - ng, ng)
        return (f"intensity {g + 1} of {of_ng} in stored C-plane {plane + 1} of "
                f"{integer_text(n_stored)}")

    values = check_block(path, rest, expected, slot)
    if values.size != expected:
        note = total = None
        every_plane = 10 + mc + ng + mc * ng  # what a file that ignores Isym holds
        if isym != 0 and values.size > expected and is_block(numbers.rest(every_plane + 1),
                                                              every_plane):
            note = f"that is the count for all {mc} planes: the file seems to ignore Isym={isym}"
            total = every_plane
        mc_text, ng_text = integer_text(mc), integer_text(ng)
        count_error(path, rest, values.size, expected, 3,
                     f"10 direct ratios + {mc_text} C angles + {ng_text} gamma angles + "
                     f"{integer_text(n_stored)}x{ng_text} intensities for Isym={isym} "
                     f"({_LDT_SYMMETRY[isym]}), Isym on line 3, Mc={mc_text} on line 4, "
                     f"Ng={ng_text} on line 6", None, note, total)
    token_lines = [ln for _, ln in rest]
    keywords["direct_ratios"] = " ".join(f"{x:g}" for x in values[:10])
    c_angles = values[10:10 + mc]
    c_lines = token_lines[10:10 + mc]
    gamma = values[10 + mc:10 + mc + ng]
    g_lines = token_lines[10 + mc:10 + mc + ng]
    stored = values[10 + mc + ng:].reshape(n_stored, ng)
    c_angles = check_increasing(path, c_angles, c_lines, "C angle", 0.0, 360.0)
    gamma = check_increasing(path, gamma, g_lines, "gamma angle", 0.0, 180.0)
    check_nonnegative(path, stored, token_lines[10 + mc + ng:], "luminous intensity")

    stored_angles = c_angles[first:last + 1]
    _ldt_check_stored_range(path, isym, c_angles, c_lines, first, last)
    rows = []
    for k, c in enumerate(c_angles):
        folded = _ldt_fold(isym, c, stored_angles)
        match = np.flatnonzero(np.abs(stored_angles - folded) <= ANGLE_TOL)
        if match.size == 0:
            raise PhotometryError(
                path, c_lines[k],
                f"the mirror image C{folded:g} of C{c:g} among the stored C-planes "
                f"{stored_angles.min():g}-{stored_angles.max():g} (Isym={isym})",
                "no such plane")
        rows.append(stored[match[0]])
    expanded = np.array(rows)
    check_symmetry(path, c_angles, c_lines, "C angle")

    flux = lamps[0]["flux_lm"]
    count = lamps[0]["number"]
    conversion = header["conversion_factor"]
    with np.errstate(over="ignore"):
        factor = np.float64(conversion) * flux / 1000.0
    if not np.isfinite(factor):
        raise PhotometryError(path, 24, "a conversion factor whose product with the lamp flux "
                              "(line 29) / 1000 is finite", f"{conversion:g} x {flux:g} / 1000 = inf")
    check_finite_candela(path, stored, factor, token_lines[10 + mc + ng:],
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
                              f"({_LDT_SYMMETRY[isym]})", f"Mc={integer_text(mc)}")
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
        if not angles_close(c[index], angle):
            raise PhotometryError(path, lines[index],
                                  f"C angle {index + 1} of {len(c)} to be {angle:g} "
                                  f"(a stored-plane limit for Isym={isym})", f"{c[index]:g}")
    if not angles_close(c[0], 0.0):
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
# Recognising the format (photometry.READERS)

#: What a file of this format shows, for the error naming every format.
EXPECTED = "a EULUMDAT file (.ldt, symmetry indicator 0-4 on line 3)"


def announced(lines):
    """EULUMDAT has no line naming the format: only the suffix or :func:`plausible` choose it."""
    return False


def plausible(lines):
    """Whether a file with no known suffix has the 26 header lines and a symmetry indicator 0-4 on line 3."""
    return len(lines) >= 26 and lines[2].strip() in ("0", "1", "2", "3", "4")
