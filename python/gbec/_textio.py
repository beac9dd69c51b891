"""Reading text input files (UTF-8, a byte order mark dropped) with errors that name the line.

Shared by the tool model, digitization and session files and by the tracker readers in gbec.io;
it depends on nothing above gbec.errors.
"""

from __future__ import annotations

import os
from pathlib import Path

from gbec.errors import InputError

UTF8_BOM = b"\xef\xbb\xbf"


def read_utf8(path: str | os.PathLike, what: str) -> str:
    """A UTF-8 text file (a byte order mark is dropped); InputError naming the line of the first
    byte that is not UTF-8. OSError passes through for the caller to word."""
    data = Path(path).read_bytes().removeprefix(UTF8_BOM)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise InputError(path, f"the {what} is not UTF-8 text (byte 0x{data[e.start]:02x}); save it as UTF-8", line) from None
