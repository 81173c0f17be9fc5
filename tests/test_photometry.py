"""Tests for mi_quadspot.photometry on real measured files and on small synthetic files."""

import math
import re
from pathlib import Path

import numpy as np
import pytest

from mi_quadspot import photometry
from references import PHOTOMETRY_DIR


DATA = PHOTOMETRY_DIR

# Formats as the README of the data folder states them.
README_FORMATS = {
    "dt106_led_track.ies": "IES LM-63-2002",
    "defined_spot.ies": "IES LM-63-1995",
    "parallel_beam.ies": "IES LM-63-2002",
    "star_focused.ies": "IESNA91",
    "display.ies": "IES 1986",
    "ledvance_floodlight_sym30.ldt": "EULUMDAT",
}
IES_FILES = sorted(name for name in README_FORMATS if name.endswith(".ies"))
LDT_FILES = sorted(name for name in README_FORMATS if name.endswith(".ldt"))
ALL_FILES = IES_FILES + LDT_FILES


def real(name):
    if not DATA.is_dir():
        pytest.skip(f"measured photometric files not present: {DATA} is missing "
                    "(they are kept outside the repository, in ../shared/photometry)")
    path = DATA / name
    if not path.is_file():
        pytest.skip(f"measured photometric file {path} is missing")
    return path


def plain_lines(path):
    """Lines of a file, decoded without the reader's help."""
    return path.read_bytes().decode("latin-1").replace("\r\n", "\n").split("\n")


def ies_numbers(path):
    """All numbers after the TILT=NONE line, by plain splitting."""
    lines = plain_lines(path)
    tilt = next(i for i, line in enumerate(lines) if line.strip().upper().startswith("TILT="))
    tokens = re.split(r"[\s,]+", " ".join(lines[tilt + 1:]).strip())
    return [float(t) for t in tokens if t]


def ldt_fields(path):
    """Header numbers and data block of a EULUMDAT file by line position."""
    lines = [line.strip() for line in plain_lines(path)]
    number = lambda i: float(lines[i - 1].replace(",", "."))  # noqa: E731 (1-based line)
    n_sets = int(number(26))
    data = [float(x.replace(",", ".")) for x in lines[26 + 6 * n_sets:] if x]
    return dict(isym=int(number(3)), mc=int(number(4)), ng=int(number(6)),
                cf=number(24), flux=number(29), n_lamps=int(number(27)), data=data)


def rel_err(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


# ---------------------------------------------------------------------------
# Real measured files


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


@pytest.mark.parametrize("name", ALL_FILES)
def test_real_values_finite_nonnegative_and_angles_increasing(name):
    """Reference: LM-63 / EULUMDAT: angles listed in increasing order,
    intensities are non-negative candela values."""
    p = photometry.read(real(name))
    for a in (p.vertical_angles, p.horizontal_angles, p.candela):
        assert np.all(np.isfinite(a))
    assert np.all(p.candela >= 0)
    assert np.max(p.candela) > 0
    assert np.all(np.diff(p.vertical_angles) > 0)
    assert np.all(np.diff(p.horizontal_angles) > 0)
    assert 0 <= p.vertical_angles[0] and p.vertical_angles[-1] <= 180


@pytest.mark.parametrize("name", ALL_FILES)
def test_real_interpolation_reproduces_table(name):
    """Reference: bilinear interpolation is exact at the grid nodes and linear
    in theta between them (the definition in Photometry.intensity)."""
    p = photometry.read(real(name))
    v, h, c = p.vertical_angles, p.horizontal_angles, p.candela
    tt, pp = np.meshgrid(v, h)
    got = p.intensity(tt, pp)
    expected = c.copy()
    expected[np.isclose(h, 360.0)] = c[0]  # 360 is the 0 plane
    assert np.all(np.isfinite(got))
    assert rel_err(got, expected) < 1e-12
    keep = h < 360.0 - 1e-9
    mid = 0.5 * (v[:-1] + v[1:])
    got_mid = p.intensity(mid[None, :], h[keep][:, None])
    assert rel_err(got_mid, 0.5 * (c[keep, :-1] + c[keep, 1:])) < 1e-12
    if v[-1] < 180.0:
        assert np.all(p.intensity(v[-1] + 1.0, h) == 0.0)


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


def test_real_readme_facts_ldt():
    """Reference: shared/photometry/README.md: 16 C-planes, gamma 0-90 at
    2.5 degrees; EULUMDAT cd/klm converted with the lamp flux of line 26c."""
    p = photometry.read(real("ledvance_floodlight_sym30.ldt"))
    assert rel_err(p.horizontal_angles, np.arange(16) * 22.5) == 0.0
    assert rel_err(p.vertical_angles, np.arange(37) * 2.5) == 0.0
    assert p.symmetry == "full"
    assert p.keywords["Isym"] == "0"
    assert abs(float(p.intensity(0.0)) - 2024.5 * 121000.0 / 1000.0) < 1e-6


def test_real_degree_sign_latin1():
    """Reference: shared/photometry/defined_spot.ies holds byte 0xB0 (a
    Latin-1 degree sign) in its [LAMPCAT] line; it must decode as latin-1."""
    p = photometry.read(real("defined_spot.ies"))
    assert p.encoding == "latin-1"
    assert p.keywords["LAMPCAT"].endswith("30\u00b0")


def test_real_quadrant_symmetry():
    """Reference: LM-63 type C: last horizontal angle 90 means symmetry in
    each quadrant, so I(phi) = I(180-phi) = I(180+phi) = I(-phi)."""
    rng = np.random.default_rng(1)
    for name in ("parallel_beam.ies", "star_focused.ies", "display.ies"):
        p = photometry.read(real(name))
        assert p.symmetry == "quadrant"
        theta = rng.uniform(0, 90, 200)
        phi = rng.uniform(0, 90, 200)
        ref = p.intensity(theta, phi)
        assert np.all(np.isfinite(ref))
        for image in (180 - phi, 180 + phi, 360 - phi, -phi, phi + 720):
            assert rel_err(p.intensity(theta, image), ref) < 1e-12


def test_real_rotational_and_periodic():
    """Reference: LM-63: a single horizontal angle means rotational symmetry;
    a full 0-360 set (EULUMDAT Isym 0) is periodic and wraps from the last
    plane (337.5) back to C0."""
    p = photometry.read(real("dt106_led_track.ies"))
    theta = np.linspace(0, 90, 50)
    assert rel_err(p.intensity(theta, 123.0), p.intensity(theta)) == 0.0
    q = photometry.read(real("ledvance_floodlight_sym30.ldt"))
    wrap = q.intensity(q.vertical_angles, 348.75)
    expected = 0.5 * (q.candela[-1] + q.candela[0])
    assert rel_err(wrap, expected) < 1e-12
    assert rel_err(q.intensity(q.vertical_angles, -22.5), q.candela[-1]) < 1e-12


def test_real_axial_profile():
    """Reference: azimuthal mean of the interpolant: for equally spaced full
    sets the plain mean over planes, for one plane that plane."""
    q = photometry.read(real("ledvance_floodlight_sym30.ldt"))
    theta, mean = q.axial_profile()
    assert rel_err(theta, q.vertical_angles) == 0.0
    assert rel_err(mean, q.candela.mean(axis=0)) < 1e-12
    p = photometry.read(real("dt106_led_track.ies"))
    assert rel_err(p.axial_profile()[1], p.candela[0]) == 0.0
    s = photometry.read(real("star_focused.ies"))  # 0, 22.5, ..., 90: trapezoid
    w = np.array([0.5, 1, 1, 1, 0.5]) / 4.0
    assert rel_err(s.axial_profile()[1], w @ s.candela) < 1e-12


# ---------------------------------------------------------------------------
# Synthetic IES files


def write(tmp_path, name, text, encoding="latin-1"):
    path = tmp_path / name
    path.write_bytes(text.encode(encoding))
    return path


def ies_text(first="IESNA:LM-63-2002", keywords="[TEST] synthetic\n[MANUFAC] nobody\n",
             tilt="TILT=NONE\n", header="1 1000 2 3 2 1 2 0 0 0\n", line11="1 1 10\n",
             body="0 45 90\n0 90\n100 50 0\n80 40 0\n"):
    return (first + "\n" if first else "") + keywords + tilt + header + line11 + body


def expect_error(path, *fragments, reader=photometry.read):
    with pytest.raises(photometry.PhotometryError) as info:
        reader(path)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message, message
    return info.value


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


# ---------------------------------------------------------------------------
# Synthetic EULUMDAT files


def ldt_text(isym=0, mc=4, ng=3, c_angles=None, gamma=(0, 45, 90), intensities=None,
             flux="2000", n_lamps="1", cf="1.0", name="synthetic", comma=False):
    """A EULUMDAT file; intensities: one list of Ng values per stored plane."""
    dc = 360.0 / mc
    c_angles = [k * dc for k in range(mc)] if c_angles is None else c_angles
    header = ["ACME", "1", str(isym), str(mc), f"{dc:g}", str(ng), "45", "R1", name, "N1",
              "f.ldt", "2024", "100", "0", "50", "90", "0", "0", "0", "0", "0", "100", "80",
              cf, "0", "1", n_lamps, "LED", flux, "3000K", "1B", "20"]
    numbers = [0.5] * 10 + list(c_angles) + list(gamma) + [x for row in intensities for x in row]
    fmt = [f"{x:g}" for x in numbers]
    if comma:
        fmt = [x.replace(".", ",") for x in fmt]
        header = [x.replace(".", ",") for x in header]
    return "\r\n".join(header + fmt) + "\r\n"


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


def test_read_dispatch(tmp_path):
    """Reference: read() picks the reader by content and extension
    (case-insensitive)."""
    rows = [[1, 1, 0]] * 4
    assert photometry.read(write(tmp_path, "A.IES", ies_text())).format == "IES LM-63-2002"
    assert photometry.read(write(tmp_path, "a.dat", ies_text())).format == "IES LM-63-2002"
    ldt = write(tmp_path, "b.dat", ldt_text(intensities=rows))
    assert photometry.read(ldt).format == "EULUMDAT"
    assert photometry.read_ies(write(tmp_path, "c.txt", ies_text())).candela.shape == (2, 3)
    expect_error(write(tmp_path, "z.dat", "hello\n"), "line 1", "IES LM-63 file")


# --------------------------------------------------------------------------
# Reader details of issue 9 (each failed before the fix).


def test_ldt_luminaire_name_starting_with_tilt_is_read_as_eulumdat(tmp_path):
    """Reference: EULUMDAT line 9 is free text (the luminaire name); 'TILT=' there is
    a name, not an IES line: the .ldt extension decides before it."""
    rows = [[10, 5, 0]] * 4
    p = photometry.read(write(tmp_path, "tilt_name.ldt", ldt_text(intensities=rows, name="TILT=NONE spot")))
    assert p.format == "EULUMDAT"
    assert p.keywords["luminaire_name"] == "TILT=NONE spot"


def test_non_ascii_digits_are_not_numbers(tmp_path):
    """Reference: LM-63 and EULUMDAT are ASCII number formats; Python's float() reads
    Arabic-Indic digits ('\u0661\u0660\u0660' = 100), the reader must not."""
    body = "0 45 90\n0 90\n\u0661\u0660\u0660 50 0\n80 40 0\n"
    path = write(tmp_path, "arabic.ies", ies_text(body=body), "utf-8")
    expect_error(path, "line 9", "a number (candela value 1 of 3", "'\u0661\u0660\u0660'")
    rows = [[10, 5, 0]] * 4
    text = ldt_text(intensities=rows).replace("\r\n2000\r\n", "\r\n\u0662\u0660\u0660\u0660\r\n")
    expect_error(write(tmp_path, "arabic.ldt", text, "utf-8"), "line 29", "flux_lm")


def test_empty_ldt_is_reported_at_line_1(tmp_path):
    """Reference: line numbers are 1-based; an empty file has no line 0."""
    error = expect_error(write(tmp_path, "empty.ldt", ""), "line 1:", "an empty file")
    assert error.line == 1
    expect_error(write(tmp_path, "empty.ies", ""), "line 1:", "an empty file")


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


@pytest.mark.parametrize("encoding", ["utf-16", "utf-16-le", "utf-16-be"])
def test_utf16_file_is_read_by_its_encoding(tmp_path, encoding):
    """Reference: a file saved as UTF-16 ('Unicode' in Windows editors), with or without
    a byte order mark, holds the same table as its ASCII original."""
    ascii_table = photometry.read(write(tmp_path, "a.ies", ies_text()))
    p = photometry.read(write(tmp_path, f"u.ies", ies_text(), encoding))
    assert p.encoding == "utf-16"
    assert rel_err(p.candela, ascii_table.candela) == 0.0
    assert rel_err(p.vertical_angles, ascii_table.vertical_angles) == 0.0


def test_broken_utf16_names_its_encoding(tmp_path):
    """Reference: a UTF-16 byte order mark followed by an odd number of bytes is not
    UTF-16; the message names the encoding, not a missing TILT line."""
    path = tmp_path / "odd.ies"
    path.write_bytes(ies_text().encode("utf-16") + b"\x41")
    error = expect_error(path, "line 1", "UTF-16")
    assert "TILT" not in str(error)


def test_vertical_angle_within_tolerance_is_set_to_the_limit(tmp_path):
    """Reference: the reader's one angle tolerance (0.001 degrees): -0.0005 is 0 written
    rounded; it is read as 0, so the measured profile (which needs the axis at 0 and
    angles in 0..180) accepts what the reader accepts. -0.002 is refused with its line."""
    p = photometry.read(write(tmp_path, "neg.ies", ies_text(body="-0.0005 45 90.0008\n0 90\n100 50 0\n80 40 0\n")))
    assert p.vertical_angles[0] == 0.0 and p.vertical_angles[-1] == 90.0008
    p = photometry.read(write(tmp_path, "top.ies", ies_text(body="0 90 180.0005\n0 90\n100 50 0\n80 40 0\n")))
    assert p.vertical_angles[-1] == 180.0
    from mi_quadspot import measured
    m = measured.Measured(p)
    assert math.isfinite(m.flux()) and m.flux() > 0
    assert measured.relative_profile(photometry.read(tmp_path / "neg.ies"))[1][0] == 1.0
    expect_error(write(tmp_path, "neg2.ies", ies_text(body="-0.002 45 90\n0 90\n100 50 0\n80 40 0\n")),
                 "line 7", "vertical angle 1 of 3 between 0 and 180", "-0.002")
    # Two angles that the tolerance makes equal are refused at the second one's line.
    expect_error(write(tmp_path, "dup.ies", ies_text(body="-0.0005 0\n0 90\n100 50\n80 40\n",
                                                     header="1 1000 2 2 2 1 2 0 0 0\n")),
                 "line 7", "increasing")


def test_photometry_refuses_vertical_angles_outside_0_180():
    """Reference: type C vertical angles are 0..180 degrees; a table built in code
    (not by the readers, which set near-limit angles to the limit) is checked too."""
    with pytest.raises(ValueError, match="leave the range 0..180"):
        photometry.Photometry(path="t", format="test", keywords={}, vertical_angles=[-0.0005, 90],
                              horizontal_angles=[0], candela=[[1, 0]], lumens_per_lamp=None,
                              n_lamps=1, candela_multiplier=1.0, tilt=None)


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


def test_empty_name_and_folder_are_named_as_such(tmp_path):
    """Reference: '' is no file name (Path('') is the current folder, which was reported as
    "Is a directory: '.'"), and a folder is not a photometric file."""
    with pytest.raises(FileNotFoundError, match="file name is empty"):
        photometry.read("")
    with pytest.raises(IsADirectoryError, match="is a folder") as info:
        photometry.read(tmp_path)
    assert str(tmp_path) in str(info.value)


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
