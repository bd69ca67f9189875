"""Atomic file output: nothing is ever half-written.

Every writer in taskfn goes through :func:`atomic_path`: the data is written
to a temporary file in the destination's folder, which replaces the
destination (``os.replace``, atomic on POSIX) only once it is complete; an
exception or an interruption leaves the destination as it was and removes
the temporary file.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path that replaces ``path`` when the block succeeds.

    Use it for libraries that write to a file name (``savefig``, netCDF,
    ``np.savez``)::

        with atomic_path("map.png") as tmp:
            fig.savefig(tmp, format="png")

    Parameters
    ----------
    path : destination (its folder is created if needed)
    suffix : suffix of the temporary file (default: the destination's), for
        writers that choose a format from the file name.
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    # the temporary file keeps the destination's suffix, so writers that pick
    # a format from the name (savefig, np.savez) behave as for the destination
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=p.suffix if suffix is None else suffix, dir=p.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`), fsynced."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Text version of :func:`write_bytes_atomic` (UTF-8)."""
    write_bytes_atomic(path, text.encode("utf-8"))
