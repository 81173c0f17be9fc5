"""What the photometric-reader tests share: the real files and small synthetic files."""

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


def rel_err(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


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
