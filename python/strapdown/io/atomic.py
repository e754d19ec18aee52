"""Output files that appear whole or not at all: written beside the target under
a hidden temporary name, then renamed over it (atomic on POSIX). On an error or
an interrupt the temporary file is removed and a previous file is untouched."""
from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path


def _temp_beside(path: Path) -> Path:
    # same directory (a rename never crosses file systems), same suffix (matplotlib
    # picks the format from it), hidden so a half-written file is not mistaken for one
    return path.with_name(f".{path.stem}.{os.getpid()}.partial{path.suffix}")


@contextmanager
def atomic_path(path):
    """Yields a temporary path to write; on success it replaces `path`."""
    path = Path(path)
    tmp = _temp_beside(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass
        raise


@contextmanager
def atomic_write(path, mode: str = "w", **kw):
    """open() for writing whose result appears only once the block completes."""
    with atomic_path(path) as tmp:
        with open(tmp, mode, **kw) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())


def figure_path(path) -> Path:
    """The file a figure is written to: matplotlib appends .png to a name without a
    suffix, so the name says so up front (and the rename finds the file)."""
    path = Path(path)
    return path if path.suffix else path.with_name(path.name + ".png")


def write_text(path, text: str) -> None:
    with atomic_write(path) as fh:
        fh.write(text)
