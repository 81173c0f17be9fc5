"""Choosing the reader and reading the text (mi_quadspot.photometry, .lexer): formats, encodings, names.

References: the real measured files in ../shared/photometry (their README's facts: counts, names,
symmetries) and small synthetic files written here, read back as the formats define them
(IES LM-63-1995/2002/2019, EULUMDAT).
"""

import pytest

from mi_quadspot import photometry
from support_photometry import expect_error, ies_text, ldt_text, real, rel_err, write


def test_real_degree_sign_latin1():
    """Reference: shared/photometry/defined_spot.ies holds byte 0xB0 (a
    Latin-1 degree sign) in its [LAMPCAT] line; it must decode as latin-1."""
    p = photometry.read(real("defined_spot.ies"))
    assert p.encoding == "latin-1"
    assert p.keywords["LAMPCAT"].endswith("30\u00b0")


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


def test_non_ascii_digits_are_not_numbers(tmp_path):
    """Reference: LM-63 and EULUMDAT are ASCII number formats; Python's float() reads
    Arabic-Indic digits ('\u0661\u0660\u0660' = 100), the reader must not."""
    body = "0 45 90\n0 90\n\u0661\u0660\u0660 50 0\n80 40 0\n"
    path = write(tmp_path, "arabic.ies", ies_text(body=body), "utf-8")
    expect_error(path, "line 9", "a number (candela value 1 of 3", "'\u0661\u0660\u0660'")
    rows = [[10, 5, 0]] * 4
    text = ldt_text(intensities=rows).replace("\r\n2000\r\n", "\r\n\u0662\u0660\u0660\u0660\r\n")
    expect_error(write(tmp_path, "arabic.ldt", text, "utf-8"), "line 29", "flux_lm")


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


def test_empty_name_and_folder_are_named_as_such(tmp_path):
    """Reference: '' is no file name (Path('') is the current folder, which was reported as
    "Is a directory: '.'"), and a folder is not a photometric file."""
    with pytest.raises(FileNotFoundError, match="file name is empty"):
        photometry.read("")
    with pytest.raises(IsADirectoryError, match="is a folder") as info:
        photometry.read(tmp_path)
    assert str(tmp_path) in str(info.value)
