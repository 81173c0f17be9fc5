"""The photometric table (mi_quadspot.photometry.table): values, interpolation, C-plane symmetries, angle ranges.

References: the real measured files in ../shared/photometry (their README's facts: counts, names,
symmetries) and small synthetic files written here, read back as the formats define them
(IES LM-63-1995/2002/2019, EULUMDAT).
"""

import math

import numpy as np
import pytest

from mi_quadspot import photometry
from support_photometry import IES_FILES, LDT_FILES, expect_error, ies_text, real, rel_err, write


ALL_FILES = IES_FILES + LDT_FILES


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
