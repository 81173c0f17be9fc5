"""The EULUMDAT reader (mi_quadspot.photometry.ldt): counts, decimals, symmetries, errors.

References: the real measured files in ../shared/photometry (their README's facts: counts, names,
symmetries) and small synthetic files written here, read back as the formats define them
(IES LM-63-1995/2002/2019, EULUMDAT).
"""

import numpy as np
import pytest

from mi_quadspot import photometry
from support_photometry import LDT_FILES, expect_error, ldt_text, plain_lines, real, rel_err, write


def ldt_fields(path):
    """Header numbers and data block of a EULUMDAT file by line position."""
    lines = [line.strip() for line in plain_lines(path)]
    number = lambda i: float(lines[i - 1].replace(",", "."))  # noqa: E731 (1-based line)
    n_sets = int(number(26))
    data = [float(x.replace(",", ".")) for x in lines[26 + 6 * n_sets:] if x]
    return dict(isym=int(number(3)), mc=int(number(4)), ng=int(number(6)),
                cf=number(24), flux=number(29), n_lamps=int(number(27)), data=data)


@pytest.mark.parametrize("name", LDT_FILES)
def test_real_ldt_counts_match_header(name):
    """Reference: EULUMDAT line layout (Stockmar 1990; AGI32 'EULUMDAT file
    format'): Isym line 3, Mc line 4, Ng line 6, conversion factor line 24,
    lamp sets from line 26; (Mc2-Mc1+1)*Ng intensities in cd/klm."""
    path = real(name)
    f = ldt_fields(path)
    mc, ng, isym = f["mc"], f["ng"], f["isym"]
    stored = {0: mc, 1: 1, 2: mc // 2 + 1, 3: mc // 2 + 1, 4: mc // 4 + 1}[isym]
    assert len(f["data"]) == 10 + mc + ng + stored * ng
    p = photometry.read(path)
    assert p.format == "EULUMDAT"
    assert p.horizontal_angles.shape == (mc,)
    assert p.vertical_angles.shape == (ng,)
    assert p.candela.shape == (mc, ng)
    assert np.array_equal(p.horizontal_angles, f["data"][10:10 + mc])
    assert np.array_equal(p.vertical_angles, f["data"][10 + mc:10 + mc + ng])
    if isym == 0:
        raw = np.array(f["data"][10 + mc + ng:]).reshape(mc, ng)
        assert rel_err(p.candela, raw * f["cf"] * f["flux"] / 1000.0) < 1e-14


def test_real_readme_facts_ldt():
    """Reference: shared/photometry/README.md: 16 C-planes, gamma 0-90 at
    2.5 degrees; EULUMDAT cd/klm converted with the lamp flux of line 26c."""
    p = photometry.read(real("ledvance_floodlight_sym30.ldt"))
    assert rel_err(p.horizontal_angles, np.arange(16) * 22.5) == 0.0
    assert rel_err(p.vertical_angles, np.arange(37) * 2.5) == 0.0
    assert p.symmetry == "full"
    assert p.keywords["Isym"] == "0"
    assert abs(float(p.intensity(0.0)) - 2024.5 * 121000.0 / 1000.0) < 1e-6


def test_ldt_comma_decimals(tmp_path):
    """Reference: EULUMDAT files from German/French tools write decimal
    commas ('22,5'); cd = cd/klm * CF * flux / 1000 (line 26c flux)."""
    rows = [[100.5, 50.25, 0.0], [90.5, 40.5, 0.0], [80.5, 30.5, 0.0], [70.5, 20.5, 0.0]]
    text = ldt_text(intensities=rows, flux="1500,0", cf="1,0", comma=True, mc=4)
    assert "100,5" in text
    p = photometry.read(write(tmp_path, "comma.ldt", text))
    assert p.format == "EULUMDAT"
    assert rel_err(p.candela, np.array(rows) * 1.5) < 1e-14
    assert p.lumens_per_lamp == 1500.0 and p.n_lamps == 1


def test_ldt_latin1_degree_and_absolute(tmp_path):
    """Reference: Latin-1 text in EULUMDAT header lines; a negative number
    of lamps marks absolute photometry (DIAL convention)."""
    rows = [[10, 5, 0]] * 4
    text = ldt_text(intensities=rows, name="spot 30\u00b0", n_lamps="-1")
    p = photometry.read(write(tmp_path, "deg.LDT", text, "latin-1"))
    assert p.keywords["luminaire_name"] == "spot 30\u00b0"
    assert p.lumens_per_lamp is None and p.n_lamps == 1


@pytest.mark.parametrize("isym", [1, 2, 3, 4])
def test_ldt_symmetry_expansion(tmp_path, isym):
    """Reference: EULUMDAT Isym: 1 one plane; 2 planes 0-180 (mirror about
    C0-C180: C -> 360-C); 3 planes 90-270 (mirror about C90-C270:
    C -> 180-C); 4 planes 0-90 (both mirrors). Mc = 8, Dc = 45."""
    mc, c = 8, [k * 45.0 for k in range(8)]
    stored_angles = {1: [0.0], 2: c[:5], 3: c[2:7], 4: c[:3]}[isym]
    rows = [[a + 1000.0, a + 500.0, 0.0] for a in stored_angles]
    p = photometry.read(write(tmp_path, f"s{isym}.ldt",
                              ldt_text(isym=isym, mc=mc, intensities=rows, flux="1000")))
    assert rel_err(p.horizontal_angles, c) == 0.0
    assert p.candela.shape == (8, 3)

    def image(angle):
        if isym == 1:
            return 0.0
        if isym == 2:
            return angle if angle <= 180 else 360 - angle
        if isym == 3:
            return 180 - angle if angle < 90 else (angle if angle <= 270 else 540 - angle)
        half = angle if angle <= 180 else 360 - angle
        return half if half <= 90 else 180 - half

    expected = np.array([[image(a) + 1000.0, image(a) + 500.0, 0.0] for a in c])
    assert rel_err(p.candela, expected) == 0.0
    assert np.all(np.isfinite(p.intensity(10.0, np.linspace(-400, 400, 81))))


def test_ldt_error_count(tmp_path):
    """Reference: EULUMDAT: (Mc2-Mc1+1)*Ng intensities for the symmetry;
    a file storing all planes despite Isym=2 is refused with a hint."""
    rows = [[1, 1, 0]] * 8
    path = write(tmp_path, "bad.ldt", ldt_text(isym=2, mc=8, intensities=rows))
    expect_error(path, "line 69", "expected 36 numbers", "5x3 intensities", "Isym=2",
                 "found 45", "ignore Isym=2")


def test_ldt_error_fields(tmp_path):
    """Reference: EULUMDAT line 3 Isym is 0-4; numeric lines hold numbers."""
    rows = [[1, 1, 0]] * 4
    text = ldt_text(intensities=rows).split("\r\n")
    bad = list(text)
    bad[2] = "5"
    expect_error(write(tmp_path, "i.ldt", "\r\n".join(bad)), "line 3", "Isym", "'5'")
    bad = list(text)
    bad[43] = "4x5"
    expect_error(write(tmp_path, "j.ldt", "\r\n".join(bad)), "line 44",
                 "a number (C angle 2 of 4)", "'4x5'", reader=photometry.read_ldt)
    expect_error(write(tmp_path, "k.ldt", "\r\n".join(text[:20])), "line 21", "end of file")


def test_ldt_luminaire_name_starting_with_tilt_is_read_as_eulumdat(tmp_path):
    """Reference: EULUMDAT line 9 is free text (the luminaire name); 'TILT=' there is
    a name, not an IES line: the .ldt extension decides before it."""
    rows = [[10, 5, 0]] * 4
    p = photometry.read(write(tmp_path, "tilt_name.ldt", ldt_text(intensities=rows, name="TILT=NONE spot")))
    assert p.format == "EULUMDAT"
    assert p.keywords["luminaire_name"] == "TILT=NONE spot"


def test_empty_ldt_is_reported_at_line_1(tmp_path):
    """Reference: line numbers are 1-based; an empty file has no line 0."""
    error = expect_error(write(tmp_path, "empty.ldt", ""), "line 1:", "an empty file")
    assert error.line == 1
    expect_error(write(tmp_path, "empty.ies", ""), "line 1:", "an empty file")
