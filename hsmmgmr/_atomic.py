"""Writing output files so that nothing is lost: atomic replacement, and outputs checked
against the inputs before any work.

:func:`atomic_write` is the one place where the toolkit's writers (the skill ``.npz``, the
demonstration CSVs, ``results.json`` and the study tables, the figures) open their output. It
writes to a temporary file in the target's folder and renames it over the target with
:func:`os.replace`, which is atomic on POSIX and Windows when both names are on the same file
system (hence the same folder). A write that fails part-way (disk full, a file-size limit, an
exception in the writer, Ctrl-C) removes the temporary file and leaves the previous file, if
any, exactly as it was. A process killed by SIGKILL can leave a ``.<name>.*.tmp`` file behind,
never a half-written target.

:func:`check_output` is what the command line calls before reading or training: it refuses an
output that is one of the command's inputs (the same file after resolving links) and an output
whose folder cannot hold it, naming the flag and the fix.
"""

from __future__ import annotations

import errno as _errno
import os
import stat
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager, suppress
from os import PathLike
from pathlib import Path
from typing import IO

__all__ = ["WriteError", "atomic_write", "check_output", "same_file", "save_figure"]


class WriteError(OSError):
    """An output file could not be written; the previous file (if any) is unchanged.

    ``str(err)`` is the message alone (no ``[Errno ..]`` prefix): it names the file, the reason
    and that nothing was replaced. ``errno`` and ``filename`` are those of the failed call.
    """

    def __str__(self) -> str:
        return str(self.strerror)


def _umask() -> int:
    # os.umask can only be read by setting it; done once, at import (single-threaded then).
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _umask()


@contextmanager
def atomic_write(
    path: str | PathLike, mode: str = "wb", *, make_parents: bool = False, **open_kwargs
) -> Iterator[IO]:
    """Open a temporary file next to ``path``; on success rename it to ``path``.

    Parameters
    ----------
    path : str or path-like
        The file to (re)place. A symbolic link is followed: the file it points to is replaced,
        as ``open(path, "w")`` would have overwritten it.
    mode : ``"wb"`` or ``"w"`` (text; ``open_kwargs`` such as ``encoding``, ``newline``).
    make_parents : create the folder of ``path`` (and its parents) first.
    **open_kwargs : passed to :func:`open` for the temporary file.

    Yields
    ------
    file object
        Write everything to it inside the ``with`` block.

    Raises
    ------
    WriteError
        The folder does not exist or is not writable, or a write failed (``ENOSPC``,
        ``EFBIG``, ...): the message names ``path`` and says that the previous file is
        unchanged. Any other exception raised inside the block propagates unchanged; in every
        case the temporary file is removed and ``path`` is left as it was.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    target = Path(os.path.realpath(path))
    folder = target.parent
    try:
        if make_parents:
            folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise _write_error(path, exc) from None
    try:
        with os.fdopen(fd, mode, **open_kwargs) as fh:
            yield fh
            fh.flush()
            # on disk before the rename: a crash right after it must not leave an empty file
            os.fsync(fh.fileno())
        # mkstemp makes the file 0600; give it the mode a plain open() would have (or keep
        # the mode of the file it replaces), so a model shared with others stays readable
        try:
            perms = stat.S_IMODE(os.stat(target).st_mode)
        except FileNotFoundError:
            perms = 0o666 & ~_UMASK
        os.chmod(tmp, perms)
        os.replace(tmp, target)
    except BaseException as exc:
        with suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, WriteError):
            raise _write_error(path, exc) from None
        raise


def save_figure(fig, path: str | PathLike, **savefig_kwargs) -> Path:
    """``fig.savefig(path, ...)`` through :func:`atomic_write` (the format from the suffix, as
    ``savefig`` would take it; ``.png`` without one). Returns ``path`` as a Path."""
    path = Path(path)
    fmt = savefig_kwargs.pop("format", None) or path.suffix.lstrip(".").lower() or "png"
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format=fmt, **savefig_kwargs)
    return path


def _write_error(path, exc: OSError) -> WriteError:
    reason = exc.strerror or exc.__class__.__name__
    hint = {
        _errno.ENOSPC: "; free some disk space",
        _errno.EFBIG: "; the file-size limit (ulimit -f) is too small",
        _errno.EACCES: "; choose a folder you can write to",
        _errno.EROFS: "; choose a folder you can write to",
        _errno.ENOENT: "; create the folder first",
    }.get(exc.errno or 0, "")
    return WriteError(
        exc.errno or 0,
        f"could not write {path}: {reason}{hint}; the previous file, if any, is unchanged",
        str(path),
    )


def same_file(a: str | PathLike, b: str | PathLike) -> bool:
    """Whether two paths name the same file: equal after resolving links, or (both existing)
    the same inode (a hard link, a bind mount)."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_output(
    out: str | PathLike,
    flag: str,
    inputs: Iterable[str | PathLike | None] = (),
    kind: str = "file",
    files: Iterable[str] = (),
) -> Path:
    """Refuse an output path before any work: one of the inputs, or a place it cannot go.

    Parameters
    ----------
    out : the output path given on the command line.
    flag : its option (``"--out"``, ``"--video"``), named in the messages.
    inputs : the command's input files (None entries are skipped).
    kind : ``"file"`` (``out`` is written) or ``"dir"`` (files are written into ``out``).
    files : for ``kind="dir"``, the names of the files that will be written into ``out``
        (each is also checked against the inputs).

    Returns
    -------
    Path of ``out``.

    Raises
    ------
    ValueError
        ``out`` (or a file to be written in it) is an input; ``out`` is a folder where a file
        is expected, or a file where a folder is expected; a parent of ``out`` is a file; or
        the nearest existing folder above it is not writable. The message names ``flag``, the
        path and the fix.
    """
    p = Path(out)
    ins = [Path(i) for i in inputs if i is not None]
    targets = [p] if kind == "file" else [p / name for name in files]
    for t in targets:
        for i in ins:
            if same_file(t, i):
                what = f"{flag} {p}" if t == p else f"{flag} {p} (its file {t.name})"
                raise ValueError(
                    f"{what} is the input file {i}: writing it would destroy the input; "
                    f"choose another {flag} path"
                )
    if kind == "file" and p.is_dir():
        raise ValueError(f"{flag} {p} is a folder; give a file name in it, e.g. {p / 'out'}")
    if kind == "dir" and p.exists() and not p.is_dir():
        raise ValueError(f"{flag} {p} is a file, not a folder; give a folder (it is created)")
    # the nearest existing folder above the output: the one it (or its folders) are made in
    above = p.parent if kind == "file" else p
    while not above.exists() and above != above.parent:
        above = above.parent
    if not above.is_dir():
        raise ValueError(
            f"{flag} {p}: {above} is a file, so no folder can be made there; choose another "
            f"{flag} path"
        )
    if not os.access(above, os.W_OK | os.X_OK):
        raise ValueError(
            f"{flag} {p}: the folder {above} is not writable; choose a folder you can write to"
        )
    return p
