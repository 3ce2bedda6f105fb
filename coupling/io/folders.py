"""Output folders given on the command line (``--out``): refused before any work if they
cannot be made, and made with a one-line error instead of a traceback.

A run or a prepare may take minutes before it writes its first file; an ``--out`` that is a
file, lies under a file, or sits where nothing can be written (``/proc``, a read-only mount,
a folder without write permission) must be refused at the start, not then. The only sure
test of "can be made" is to make it, so :func:`check_creatable` makes what is missing of
the folder and removes it again (or, for an existing folder, creates and removes a probe
file in it): nothing is left behind.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from coupling.errors import UserError


def _why(exc: OSError) -> str:
    return exc.strerror or str(exc)


def check_creatable(folder: str | os.PathLike, flag: str = "--out") -> None:
    """UserError naming ``flag`` and ``folder`` if the folder cannot be made and written to."""
    p = Path(folder)
    if p.exists():
        if not p.is_dir():
            raise UserError(f"{flag} {p}: exists and is not a folder")
        try:
            fd, probe = tempfile.mkstemp(prefix=".heleshaw-probe-", dir=p)
            os.close(fd)
            os.unlink(probe)
        except OSError as exc:
            raise UserError(f"{flag} {p}: cannot write in this folder ({_why(exc)})") from None
        return
    missing = []
    parent = p
    while not parent.exists():
        missing.append(parent)
        if parent.parent == parent:
            break
        parent = parent.parent
    if parent.exists() and not parent.is_dir():
        raise UserError(f"{flag} {p}: {parent} is a file, not a folder")
    try:
        p.mkdir(parents=True)
    except OSError as exc:
        raise UserError(f"{flag} {p}: cannot create this folder ({_why(exc)})") from None
    for made in missing:                     # deepest first: remove what was made, only that
        try:
            made.rmdir()
        except OSError:
            break


def make_folder(folder: str | os.PathLike, flag: str = "--out", *, exist_ok: bool = True) -> Path:
    """``mkdir -p`` with a one-line UserError; with ``exist_ok=False`` an existing folder is
    FileExistsError (left to the caller, which may pick another name)."""
    p = Path(folder)
    try:
        p.mkdir(parents=True, exist_ok=exist_ok)
    except FileExistsError:
        if p.is_dir():                       # only with exist_ok=False
            raise
        raise UserError(f"{flag} {p}: exists and is not a folder") from None
    except OSError as exc:
        raise UserError(f"{flag} {p}: cannot create this folder ({_why(exc)})") from None
    return p
