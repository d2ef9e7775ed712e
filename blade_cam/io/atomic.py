"""Atomic file output: write to a temporary name in the same folder, then rename."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path that replaces ``path`` only if the block succeeds.

    The temporary file lives in the destination folder (so the final rename is atomic)
    and keeps the destination's suffix, so writers that dispatch on the extension work.
    On any exception the temporary file is removed and ``path`` is left untouched.

    Parameters
    ----------
    path : path-like
        Final destination.

    Yields
    ------
    pathlib.Path
        Where to write.
    """
    final = Path(path)
    folder = final.parent if str(final.parent) else Path(".")
    if not folder.is_dir():
        from blade_cam.errors import BladeCamInputError

        raise BladeCamInputError(f"{final}: output folder {folder} does not exist")
    fd, tmp_name = tempfile.mkstemp(prefix=f".{final.stem}.", suffix=final.suffix, dir=folder)
    os.close(fd)
    tmp = Path(tmp_name)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file normal permissions
    try:
        yield tmp
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (UTF-8).

    Parameters
    ----------
    path : path-like
        Destination.
    text : str
        Content.

    Returns
    -------
    pathlib.Path
        The destination path.
    """
    with atomic_output(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def _input_error(message: str):
    from blade_cam.errors import BladeCamInputError

    return BladeCamInputError(message)


def _label(path: Path, option: str | None) -> str:
    return f"{option} {path}" if option else str(path)


def _probe_writable(folder: Path, label: str) -> None:
    """Create and remove a temporary file in ``folder``: the only test root cannot fool."""
    try:
        fd, name = tempfile.mkstemp(prefix=".blade_cam_probe.", dir=folder)
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise _input_error(f"{label}: cannot write in folder {folder} ({reason})") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(name)


def check_output_file(
    path: str | os.PathLike,
    *,
    suffixes: tuple[str, ...] | None = None,
    option: str | None = None,
) -> Path:
    """Check, before any work, that a file can be written at ``path``.

    The parent folder must exist and accept a new file (tried for real: permission bits do
    not stop root, a read-only or virtual file system such as ``/proc`` does), ``path``
    must not be a folder, and its suffix must be one of ``suffixes`` (case-insensitive).

    Parameters
    ----------
    path : path-like
        Destination file.
    suffixes : tuple of str, optional
        Accepted suffixes with the dot (``(".ply", ".obj")``); any suffix when omitted.
    option : str, optional
        Command-line option or parameter named in the message (``"--report"``).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    BladeCamInputError
        One line naming the option and the path and what is wrong.
    """
    final = Path(path)
    label = _label(final, option)
    if not str(path).strip():
        raise _input_error(f"{option or 'output'}: empty file name")
    if "\x00" in str(path):
        raise _input_error(f"{option or 'output'} {str(path)!r}: a file name cannot hold NUL")
    if suffixes is not None and final.suffix.lower() not in suffixes:
        raise _input_error(
            f"{label}: unknown output format {final.suffix or '(none)'!r} "
            f"(expected {', '.join(suffixes)})"
        )
    if final.is_dir():
        raise _input_error(f"{label}: is an existing folder, expected a file name")
    folder = final.parent if str(final.parent) else Path(".")
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        raise _input_error(f"{label}: output folder {folder} {what}")
    _probe_writable(folder, label)
    return final


def check_output_folder(path: str | os.PathLike, *, option: str | None = None) -> Path:
    """Check, before any work, that ``path`` is (or can be created as) a writable folder.

    An existing folder must accept new files; a missing one must have an existing, writable
    parent. An existing file of that name is refused.

    Parameters
    ----------
    path : path-like
        Destination folder.
    option : str, optional
        Command-line option or parameter named in the message.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    BladeCamInputError
    """
    out = Path(path)
    label = _label(out, option)
    if not str(path).strip():
        raise _input_error(f"{option or 'output folder'}: empty folder name")
    if "\x00" in str(path):
        raise _input_error(f"{option or 'output folder'} {str(path)!r}: a name cannot hold NUL")
    if out.exists() and not out.is_dir():
        raise _input_error(f"{label}: exists and is not a folder")
    if out.is_dir():
        _probe_writable(out, label)
        return out
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        what = "is not a folder" if parent.exists() else "does not exist"
        raise _input_error(f"{label}: parent folder {parent} {what}")
    _probe_writable(parent, label)
    return out


@contextlib.contextmanager
def atomic_outputs(*paths: str | os.PathLike) -> Iterator[tuple[Path, ...]]:
    """Several outputs written as one set: all replace their destinations, or none does.

    Yields one temporary path per destination (see :func:`atomic_output`). They are renamed
    into place only after the whole block succeeded; on any exception (including
    ``KeyboardInterrupt``) every temporary file is removed and no destination changes.

    Parameters
    ----------
    *paths : path-like
        Destinations (``None`` entries are passed through as ``None``).

    Yields
    ------
    tuple of pathlib.Path or None
    """
    with contextlib.ExitStack() as stack:
        tmps = tuple(None if p is None else stack.enter_context(atomic_output(p)) for p in paths)
        yield tmps


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike) -> Iterator[Path]:
    """Build a folder under a temporary sibling name and publish it whole.

    The block writes into a new, empty temporary folder next to ``path`` (same parent,
    so the renames stay on one file system). When the block succeeds, an existing
    ``path`` is first renamed aside, the new folder renamed to ``path``, then the old one
    removed: readers see the previous complete set or the new complete set, never a mix
    (between the two renames, for microseconds, no folder at all). On any exception,
    ``KeyboardInterrupt`` included (the CLI raises one for SIGTERM), the temporary folder
    is removed and ``path`` is left as it was.

    Parameters
    ----------
    path : path-like
        Final folder. Whatever it holds is replaced by the new set: callers check first that
        it holds nothing else of value.

    Yields
    ------
    pathlib.Path
        The temporary folder to write into.
    """
    import shutil

    final = Path(path)
    parent = final.parent if str(final.parent) else Path(".")
    if final.exists() and not final.is_dir():
        raise _input_error(f"{final}: exists and is not a folder")
    if not parent.is_dir():
        raise _input_error(f"{final}: parent folder {parent} does not exist")
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.new-", dir=parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes 0700; give the folder normal permissions
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    try:
        if final.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{final.name}.old-", dir=parent))
            os.replace(final, old / final.name)
        os.replace(tmp, final)
    except BaseException:
        if old is not None and not final.exists() and (old / final.name).exists():
            os.replace(old / final.name, final)  # put the previous set back
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
