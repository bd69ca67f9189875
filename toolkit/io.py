"""File input and atomic file output: nothing is ever half-written.

Every writer in taskfn goes through :func:`atomic_path`: the data is written
to a temporary file in the destination's folder, which replaces the
destination (``os.replace``, atomic on POSIX) only once it is complete; an
exception or an interruption leaves the destination as it was and removes
the temporary file. :func:`check_output_file` refuses a destination that
cannot be a file (a directory, or under a file) before any work is done
(:func:`check_output_dir`: an output folder that cannot be one);
:func:`read_input_bytes` reads a file the user named, refusing a directory
in one line.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from toolkit.errors import InputError


def check_file_input(path: str | os.PathLike) -> Path:
    """``path`` as a :class:`Path`; an :class:`~toolkit.errors.InputError` if it is a directory.

    A missing file is left to the reader (a :class:`FileNotFoundError`, one line on the command line).
    """
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{p}: is a directory, expected a file")
    return p


def read_input_bytes(path: str | os.PathLike) -> bytes:
    """The bytes of a file the user named (see :func:`check_file_input`)."""
    return check_file_input(path).read_bytes()


def check_output_file(path: str | os.PathLike) -> Path:
    """Refuse a destination that cannot be written as a file, before any work is done.

    Raises
    ------
    InputError
        ``path`` is a directory, or its nearest existing parent is not a directory or not writable.
    """
    p = check_file_input(path)      # not a directory
    _check_parents(p, str(p))
    return p


def _check_parents(p: Path, where: str) -> None:
    """The nearest existing parent of ``p`` is a directory this process may write in."""
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise InputError(f"{where}: {parent} is not a directory")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise InputError(f"{where}: permission denied (cannot write in {parent})")
            return


def check_output_dir(path: str | os.PathLike) -> Path:
    """Refuse an output folder that cannot be one (an existing file, or under a file), before any work is done.

    Raises
    ------
    InputError
        ``PATH: is a file, expected a directory`` (or a parent that is not a directory, or no permission
        to write there).
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{p}: is a file, expected a directory")
    if p.is_dir():
        if not os.access(p, os.W_OK | os.X_OK):
            raise InputError(f"{p}: permission denied (cannot write in it)")
    else:
        _check_parents(p, str(p))
    return p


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
    p = check_output_file(path)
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
