"""Writing files so that a failure never leaves a half-written one: the map files, the
map-server pairs and the point clouds all write through :func:`write_atomically`."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

#: What a file gets: its bytes, or a function that writes them to an open binary file.
Content = bytes | Callable[[BinaryIO], object]


def with_suffix_added(path: str | os.PathLike[str], suffix: str, *names: str) -> Path:
    """``path`` with ``suffix`` added, not put in place of another one ("office.2026-12-25"
    must not become "office.npz" and overwrite another day's map); a path that already ends
    in ``suffix``, or in one of ``names`` (the suffixes of files that go with it), keeps its
    stem."""
    p = Path(path)
    if p.suffix == suffix:
        return p
    if p.suffix in names:
        p = p.with_suffix("")
    return p.with_name(p.name + suffix)


def write_atomically(*files: tuple[Path, Content]) -> None:
    """Write each ``(path, content)``: every file to a temporary one beside it first, then all
    renamed into place, in the order given, after checking that no folder is missing and no
    name is taken by a folder. A failure before the renames (a full disk, a folder in the way,
    an error while writing) leaves the old files as they were and no temporary file behind;
    only a rename failing, or the process dying, between two renames leaves a new file beside
    an old one.

    Raises
    ------
    FileNotFoundError
        A file's folder does not exist (named, not the temporary file).
    IsADirectoryError
        A file's name is a folder.
    OSError
        Writing failed (a full disk): its ``filename`` is the file's, not the temporary one's.
    """
    for path, _ in files:
        if not path.parent.is_dir():
            raise FileNotFoundError(f"{path}: folder {path.parent} does not exist")
        if path.is_dir():
            raise IsADirectoryError(f"{path}: is a folder; not written")
    tmps = [path.with_name(path.name + ".tmp") for path, _ in files]
    try:
        for tmp, (path, content) in zip(tmps, files, strict=True):
            try:
                if isinstance(content, bytes):
                    tmp.write_bytes(content)
                else:
                    with open(tmp, "wb") as fh:
                        content(fh)
            except OSError as exc:  # a full disk says only "No space left on device"
                if exc.errno is not None and exc.filename in (None, str(tmp)):
                    exc.filename = str(path)  # (one without an errno keeps its message)
                raise
        for tmp, (path, _) in zip(tmps, files, strict=True):
            os.replace(tmp, path)
    finally:  # a write or rename that failed leaves no temporary file behind
        for tmp in tmps:
            tmp.unlink(missing_ok=True)
