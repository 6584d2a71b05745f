"""Writing results: complete or absent (write to a temporary file, then rename)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable, Union

__all__ = ["atomic_write", "atomic_write_text", "save_figure"]

PathLike = Union[str, "os.PathLike[str]"]


def atomic_write(path: PathLike, write: Callable[[str], None]) -> Path:
    """Call ``write(temporary_path)`` and rename the result onto ``path``.

    The temporary file sits in the destination's folder (so the rename is atomic) and keeps the
    destination's suffix (so writers that pick a format from it, like matplotlib, still do).
    If ``write`` raises, the temporary file is removed and ``path`` is left untouched.
    """
    destination = Path(path)
    destination.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(
        dir=destination.parent, prefix=f".{destination.stem}.", suffix=destination.suffix
    )
    os.close(handle)
    try:
        write(temporary)
        # mkstemp creates the file private (0600); give the result the usual permissions.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)
        os.replace(temporary, destination)
    except BaseException:
        if os.path.exists(temporary):
            os.unlink(temporary)
        raise
    return destination


def atomic_write_text(path: PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""

    def write(temporary: str) -> None:
        with open(temporary, "w", encoding="utf-8") as stream:
            stream.write(text)

    return atomic_write(path, write)


def save_figure(figure, path: PathLike, dpi: int = 150) -> Path:
    """Save a matplotlib figure (format from the suffix: .png, .pdf, .svg) atomically."""
    return atomic_write(path, lambda temporary: figure.savefig(temporary, dpi=dpi))
