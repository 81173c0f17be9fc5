"""Zip archive members read within bounds: the MVR plot, the GDTFs inside it and their models.

A member's decompressed size and its compression ratio are checked from the
archive's directory before a byte is inflated, and reading stops at the
declared size (``zipfile`` streams a member and never inflates past it), so
a 28 KB plot whose GDTF claims 2 GiB is refused, naming the member, in
constant memory.
"""

import zipfile
import zlib

__all__ = ['ArchiveError', 'read_member', 'MAX_MEMBER_BYTES', 'MAX_RATIO', 'RATIO_FROM']

#: Largest decompressed member read (bytes): 256 MiB. Real GDTFs with their models are a few
#: tens of MB; a GeneralSceneDescription.xml of 10000 fixtures is about 20 MB.
MAX_MEMBER_BYTES = 256 * 2 ** 20

#: Largest ratio of decompressed to compressed size for a member above :data:`RATIO_FROM`:
#: XML and meshes deflate 5-50 times; deflate's own limit is about 1032 (a zip bomb's ratio).
MAX_RATIO = 200

#: Members up to this size (1 MiB) are read whatever their ratio: they cost no memory.
RATIO_FROM = 2 ** 20


class ArchiveError(ValueError):
    """An archive member beyond the bounds (or unreadable): the message names the member."""


def read_member(archive, name, where=''):
    """The bytes of member ``name`` of the ``zipfile.ZipFile`` ``archive``, within the bounds.

    Parameter ``where`` (str): what the archive is, for the message (``"GDTF 'X.gdtf': "``).
    Raises ArchiveError naming the member, its sizes and the bound it passes.
    """
    try:
        info = archive.getinfo(name)
    except KeyError:
        raise ArchiveError(f"{where}member {name!r} is not in the archive") from None
    size, packed = info.file_size, max(info.compress_size, 1)
    if size > MAX_MEMBER_BYTES:
        raise ArchiveError(f"{where}member {name!r} inflates to {size} bytes, more than the "
                           f"{MAX_MEMBER_BYTES} bytes read from one member: not read")
    if size > RATIO_FROM and size > MAX_RATIO * packed:
        raise ArchiveError(f"{where}member {name!r} inflates {size / packed:.0f} times ({packed} to "
                           f"{size} bytes), more than the {MAX_RATIO} of real files: not read "
                           f"(a zip bomb?)")
    try:
        with archive.open(info) as stream:
            return stream.read(size)
    except (zipfile.BadZipFile, zlib.error, OSError, EOFError, RuntimeError, ValueError,
            NotImplementedError) as error:  # a bad CRC, a broken stream, an encrypted member
        raise ArchiveError(f"{where}member {name!r} cannot be read: {type(error).__name__}: {error}") from error
