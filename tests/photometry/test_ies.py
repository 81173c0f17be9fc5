"""The IES LM-63 reader (mi_quadspot.photometry.ies): counts, multipliers, TILT, versions, errors.

References: the real measured files in ../shared/photometry (their README's facts: counts, names,
symmetries) and small synthetic files written here, read back as the formats define them
(IES LM-63-1995/2002/2019, EULUMDAT).
"""

import re

import numpy as np
import pytest

from mi_quadspot import photometry
from support_photometry import IES_FILES, README_FORMATS, expect_error, ies_text, ldt_text, plain_lines, real, rel_err, write


def ies_numbers(path):
    """All numbers after the TILT=NONE line, by plain splitting."""
    lines = plain_lines(path)
    tilt = next(i for i, line in enumerate(lines) if line.strip().upper().startswith("TILT="))
    tokens = re.split(r"[\s,]+", " ".join(lines[tilt + 1:]).strip())
    return [float(t) for t in tokens if t]


@pytest.mark.parametrize("name", IES_FILES)
def test_real_ies_counts_match_header(name):
    """Reference: LM-63 layout (10 numbers after TILT, then ballast factor,
    ballast-lamp factor/future use, watts, then angles and n_h rows of n_v
    candela values); header read here by plain splitting, not by the reader."""
    path = real(name)
    nums = ies_numbers(path)
    multiplier, nv, nh = nums[2], int(nums[3]), int(nums[4])
    ballast, second = nums[10], nums[11]
    assert len(nums) == 13 + nv + nh + nv * nh
    p = photometry.read(path)
    assert p.format == README_FORMATS[name]
    assert p.vertical_angles.shape == (nv,)
    assert p.horizontal_angles.shape == (nh,)
    assert p.candela.shape == (nh, nv)
    assert p.n_lamps == int(nums[0])
    assert p.lumens_per_lamp == (None if nums[1] == -1 else nums[1])
    assert p.candela_multiplier == multiplier
    assert np.array_equal(p.vertical_angles, nums[13:13 + nv])
    assert np.array_equal(p.horizontal_angles, nums[13 + nv:13 + nv + nh])
    blp = second if p.format in ("IES 1986", "IESNA91", "IES LM-63-1995") else 1.0
    raw = np.array(nums[13 + nv + nh:]).reshape(nh, nv)
    assert rel_err(p.candela, raw * multiplier * ballast * blp) < 1e-14


def test_real_readme_facts_dt106():
    """Reference: shared/photometry/README.md: 181 vertical angles 0-90 at
    0.5 degrees, one horizontal angle, absolute photometry (lumens -1).
    The README says 'candela multiplier 1' but the file's header says 1.498:
    the file wins."""
    p = photometry.read(real("dt106_led_track.ies"))
    assert p.vertical_angles.size == 181
    assert rel_err(p.vertical_angles, np.arange(181) * 0.5) == 0.0
    assert p.horizontal_angles.size == 1 and p.symmetry == "rotational"
    assert p.lumens_per_lamp is None
    assert p.candela_multiplier == 1.498
    assert abs(float(p.intensity(0.0)) - 9769.798 * 1.498) < 1e-9


def test_synthetic_ies_basic_and_multiplier(tmp_path):
    """Reference: LM-63-2002: candela values times the candela multiplier
    (and the ballast factor); first line 'IESNA:LM-63-2002'."""
    path = write(tmp_path, "a.ies", ies_text(line11="0.5 0.25 10\n"))
    p = photometry.read(path)
    assert p.format == "IES LM-63-2002"
    assert p.keywords == {"TEST": "synthetic", "MANUFAC": "nobody"}
    # 2002: the second number is 'future use' and scales nothing.
    assert rel_err(p.candela, np.array([[100, 50, 0], [80, 40, 0]]) * 2 * 0.5) == 0.0
    assert p.ballast_lamp_factor is None and p.ballast_factor == 0.5
    assert p.symmetry == "quadrant"


def test_synthetic_ies_1995_ballast_lamp_factor(tmp_path):
    """Reference: LM-63-1995 line 11: ballast factor, ballast-lamp
    photometric factor, input watts; both factors multiply the candela."""
    path = write(tmp_path, "b.ies", ies_text(first="IESNA:LM-63-1995", line11="0.5 0.25 10\n"))
    p = photometry.read(path)
    assert p.ballast_lamp_factor == 0.25
    assert rel_err(p.candela[0], np.array([100, 50, 0]) * 2 * 0.5 * 0.25) == 0.0


def test_synthetic_ies_2019_commas_spread_and_more(tmp_path):
    """Reference: LM-63-2019 ('IES:LM-63-2019' first line); LM-63 allows
    numbers separated by commas and/or blanks over any number of lines;
    [MORE] continues the previous keyword."""
    body = "0,\n45\n,90\n0,90,180\n1,2,3\n4\n5 6\n7,8,9\n"
    text = ies_text(first="IES:LM-63-2019", keywords="[TEST] x\n[MORE] y\n",
                    header="1\n-1\n1\n3\n3\n1\n2\n0\n0\n0\n", line11="1,1.00001,10\n", body=body)
    p = photometry.read(write(tmp_path, "c.ies", text))
    assert p.format == "IES LM-63-2019"
    assert p.keywords["TEST"] == "x\ny"
    assert p.lumens_per_lamp is None
    assert rel_err(p.candela, np.arange(1, 10).reshape(3, 3)) == 0.0
    assert p.symmetry == "bilateral"
    assert rel_err(p.intensity([0, 45], [270, 270]), [4, 5]) == 0.0


def test_synthetic_ies_starts_at_tilt(tmp_path):
    """Reference: 1986-style files may have no label lines at all, so the
    file starts at 'TILT='."""
    p = photometry.read(write(tmp_path, "d.ies", ies_text(first="", keywords="")))
    assert p.format == "IES 1986"
    assert p.keywords == {}
    assert p.candela.shape == (2, 3)


def test_synthetic_ies_latin1_degree_sign(tmp_path):
    """Reference: files from Windows tools carry Latin-1 bytes such as 0xB0
    (degree sign); not valid UTF-8, so they are decoded as Latin-1."""
    path = write(tmp_path, "e.ies", ies_text(keywords="[LAMP] 30\u00b0 spot\n"), "latin-1")
    p = photometry.read(path)
    assert p.keywords["LAMP"] == "30\u00b0 spot" and p.encoding == "latin-1"
    path = write(tmp_path, "e8.ies", ies_text(keywords="[LAMP] 30\u00b0 spot\n"), "utf-8")
    assert photometry.read(path).keywords["LAMP"] == "30\u00b0 spot"


def test_synthetic_ies_tilt_include(tmp_path):
    """Reference: LM-63 TILT=INCLUDE: lamp-to-luminaire geometry, number of
    angle/factor pairs, the angles, the multiplying factors."""
    tilt = "TILT=INCLUDE\n1\n3\n0 45 90\n1.0 0.9\n0.8\n"
    p = photometry.read(write(tmp_path, "f.ies", ies_text(tilt=tilt)))
    assert p.tilt_geometry == 1
    angles, factors = p.tilt
    assert rel_err(angles, [0, 45, 90]) == 0.0 and rel_err(factors, [1, 0.9, 0.8]) == 0.0
    assert p.candela.shape == (2, 3)


def test_synthetic_ies_bilateral_90_270(tmp_path):
    """Reference: LM-63-1995: horizontal angles 90 to 270 mean symmetry about
    the C90-C270 plane, so I(phi) = I(180 - phi)."""
    text = ies_text(first="IESNA:LM-63-1995", header="1 1000 1 2 3 1 2 0 0 0\n",
                    body="0 90\n90 180 270\n10 0\n20 0\n30 0\n")
    p = photometry.read(write(tmp_path, "g.ies", text))
    assert p.symmetry == "bilateral_90_270"
    assert rel_err(p.intensity(0.0, [0, 45, 90, 135, 180, 225, 270, 315]),
                   [20, 15, 10, 15, 20, 25, 30, 25]) < 1e-12


def test_synthetic_ies_outside_vertical_range_and_nan(tmp_path):
    """Reference: Photometry.intensity contract: 0 outside the measured
    vertical range, NaN in gives NaN out."""
    p = photometry.read(write(tmp_path, "h.ies", ies_text()))
    out = p.intensity([-1.0, 91.0, np.nan, 0.0])
    assert out[0] == 0 and out[1] == 0 and np.isnan(out[2]) and out[3] == 200


def test_error_tilt_filename(tmp_path):
    """Reference: LM-63 TILT=<filename> refers to a separate file; this
    reader refuses it and says so."""
    path = write(tmp_path, "t.ies", ies_text(tilt="TILT=lamp.tlt\n"))
    e = expect_error(path, "line 4", "TILT=<filename>", "not supported", "TILT=lamp.tlt")
    assert e.line == 4


@pytest.mark.parametrize("ptype, label", [(2, "type B"), (3, "type A")])
def test_error_photometric_type_a_b(tmp_path, ptype, label):
    """Reference: LM-63 photometric type 1 = C, 2 = B, 3 = A; only C is
    supported."""
    path = write(tmp_path, "p.ies", ies_text(header=f"1 1000 2 3 2 {ptype} 2 0 0 0\n"))
    expect_error(path, "line 5", "photometric type 1 (type C)", label, "only type C")


def test_error_too_few_numbers(tmp_path):
    """Reference: LM-63: n_v + n_h + n_v*n_h numbers follow the header;
    a short table is an error naming expected vs found."""
    path = write(tmp_path, "s.ies", ies_text(body="0 45 90\n0 90\n100 50 0\n80 40\n"))
    expect_error(path, "line 10", "expected 11 numbers", "only 10", "line 5")


def test_error_too_many_numbers(tmp_path):
    """Reference: LM-63: the header fixes the count; extra numbers are an
    error at the first extra one."""
    path = write(tmp_path, "m.ies", ies_text(body="0 45 90\n0 90\n100 50 0\n80 40 0\n7\n"))
    expect_error(path, "line 11", "expected 11 numbers", "more than 11, the first extra one")


def test_error_missing_tilt(tmp_path):
    """Reference: LM-63: a TILT= line separates keywords and numbers."""
    path = write(tmp_path, "n.ies", ies_text(tilt=""))
    expect_error(path, "line 4", "TILT=NONE", "no TILT line")


def test_error_non_numeric_token(tmp_path):
    """Reference: LM-63: everything after TILT is numbers."""
    path = write(tmp_path, "x.ies", ies_text(body="0 45 90\n0 9O\n100 50 0\n80 40 0\n"))
    expect_error(path, "line 8", "a number (horizontal angle 2 of 2)", "'9O'")
    path = write(tmp_path, "y.ies", ies_text(header="1 1000 2 three 2 1 2 0 0 0\n"))
    expect_error(path, "line 5", "number of vertical angles", "'three'")


def test_error_vertical_not_increasing(tmp_path):
    """Reference: LM-63: vertical angles are listed in increasing order."""
    path = write(tmp_path, "v.ies", ies_text(body="0 45\n40\n0 90\n100 50 0\n80 40 0\n"))
    expect_error(path, "line 8", "vertical angles increasing", "greater than the previous one, 45",
                 "found 40")


def test_error_horizontal_range(tmp_path):
    """Reference: LM-63 type C: the last horizontal angle is 0, 90, 180 or
    360 (more than 180: no symmetry); 0-120 implies no known symmetry."""
    path = write(tmp_path, "r.ies", ies_text(body="0 45 90\n0 120\n100 50 0\n80 40 0\n"))
    expect_error(path, "line 8", "0-90 (quadrant symmetry)", "0 to 120")


def test_error_negative_candela_and_unknown_version(tmp_path):
    """Reference: LM-63: candela values are intensities (>= 0); the first
    line, when it starts with IESNA/IES:, names a known version."""
    path = write(tmp_path, "neg.ies", ies_text(body="0 45 90\n0 90\n100 -5 0\n80 40 0\n"))
    expect_error(path, "line 9", "candela value >= 0", "-5")
    path = write(tmp_path, "ver.ies", ies_text(first="IESNA:LM-63-2030"))
    expect_error(path, "line 1", "known format line", "IESNA:LM-63-2030")


def test_huge_count_is_written_short_in_the_message(tmp_path):
    """Reference: a count of 1e308 vertical angles is an integer to Python (309 digits);
    the message writes it as 1e+308 and stays short."""
    path = write(tmp_path, "huge.ies", ies_text(header="1 1000 2 1e308 2 1 2 0 0 0\n"))
    error = expect_error(path, "1e+308")
    assert not re.search(r"\d{20}", str(error)), str(error)
    assert len(str(error)) < 400 + len(str(path)), str(error)
    rows = [[10, 5, 0]] * 4
    text = ldt_text(intensities=rows).split("\r\n")
    text[5] = "1e308"  # Ng, line 6
    error = expect_error(write(tmp_path, "huge.ldt", "\r\n".join(text)), "1e+308")
    assert not re.search(r"\d{20}", str(error)), str(error)


def test_extra_numbers_stop_at_the_first_extra_one(tmp_path):
    """Reference: LM-63: the header fixes the count; the error is at the first extra
    number, found without splitting the 5 MB of numbers that follow it. Peak memory
    (tracemalloc) stays below 5 times the file (the text and its decoded copy); reading
    every number, as before, took 317 MB (60 times) and 17 s for this file."""
    import tracemalloc
    extra = "1 2 3 4 5 6 7 8 9 10 " * 250_000 + "\n"  # 5 MB of numbers on one line
    path = write(tmp_path, "long.ies", ies_text(body="0 45 90\n0 90\n100 50 0\n80 40 0\n" + extra))
    size = path.stat().st_size
    tracemalloc.start()
    try:
        expect_error(path, "line 11", "more than 11, the first extra one here")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 5 * size, (peak, size)


def test_candela_overflowing_float64_is_refused_at_its_line(tmp_path):
    """Reference: float64 ends at 1.8e308: a candela value of 1e300 times a multiplier of 1e10
    (IES) is no number, nor a conversion factor of 1e300 times a lamp flux of 1e300 (EULUMDAT);
    refused at the value's or the factor's line, not passed on as inf."""
    path = write(tmp_path, "over.ies", ies_text(header="1 1000 1e10 3 2 1 2 0 0 0\n",
                                               body="0 45 90\n0 90\n1e300 50 0\n80 40 0\n"))
    expect_error(path, "line 9", "stays finite", "1e+300", "inf")
    rows = [[10, 5, 0]] * 4
    text = ldt_text(intensities=rows, cf="1e300", flux="1e300")
    expect_error(write(tmp_path, "over.ldt", text), "line 24", "conversion factor", "inf")
