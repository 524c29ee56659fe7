"""Reading input files defensively and writing output files whole.

Reading: only regular files are read (a FIFO, a device such as ``/dev/zero``, a directory or a
socket is refused before anything blocks or fills memory), each kind of input up to a size
limit. ``open_regular`` opens without blocking (``O_NONBLOCK``: opening a FIFO would wait for a
writer), then checks what it opened.

Writing: ``atomic_write`` writes beside the target (``.NAME.partial``) and renames it into
place, removing the partial file whatever stops it; ``output_errors`` turns the operating
system's write errors (and OpenUSD's, which carry them as text) into one ``OutputError``
naming the file: disk full (ENOSPC), read-only file system (EROFS), I/O error (EIO), ...
"""

from __future__ import annotations

import errno as errnos
import fcntl
import os
import re
import stat
from contextlib import contextmanager
from pathlib import Path

from ..errors import _NO_VALUE, OutputError, SceneError

MAX_SCENE_BYTES = 64 * 2**20  # a scene file (inline meshes of ~10^6 vertices fit)
MAX_MESH_BYTES = 512 * 2**20  # a mesh file read by meshio
MAX_RUN_INFO_BYTES = 2 * MAX_SCENE_BYTES  # run.json holds the scene as parsed


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def _size(n: int) -> str:
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n} bytes"


def open_regular(path, limit: int, *, what: str, source: str | None = None,
                 key: str | None = None, value=_NO_VALUE) -> int:
    """A read-only file descriptor of the regular file ``path`` of at most ``limit`` bytes;
    ``SceneError(source, key, value)`` otherwise (missing, not a regular file, too large,
    unreadable). ``what`` names the file in the message ("scene file", "mesh file")."""
    path = os.fspath(path)
    source = path if source is None else source
    try:
        mode = os.stat(path).st_mode  # (a socket cannot be opened; say what it is)
        if not stat.S_ISREG(mode):
            raise SceneError(f"the {what} is {_kind(mode)}, not a regular file", source, key,
                             value)
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise SceneError(f"no such {what}", source, key, value) from None
    except OSError as exc:
        raise SceneError(f"cannot read {what}: {exc.strerror or exc}", source, key,
                         value) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise SceneError(f"the {what} is {_kind(st.st_mode)}, not a regular file", source,
                             key, value)
        if st.st_size > limit:
            raise SceneError(f"the {what} is {_size(st.st_size)}, more than the limit of "
                             f"{_size(limit)}", source, key, value)
        fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) & ~os.O_NONBLOCK)
    except BaseException:
        os.close(fd)
        raise
    return fd


def read_regular(path, limit: int, *, what: str, source: str | None = None,
                 key: str | None = None, value=_NO_VALUE) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (``open_regular``)."""
    fd = open_regular(path, limit, what=what, source=source, key=key, value=value)
    try:
        with os.fdopen(fd, "rb") as f:
            data = f.read(limit + 1)
    except OSError as exc:
        raise SceneError(f"cannot read {what}: {exc.strerror or exc}",
                         os.fspath(path) if source is None else source, key, value) from None
    if len(data) > limit:
        raise SceneError(f"the {what} grew past the limit of {_size(limit)} while read",
                         os.fspath(path) if source is None else source, key, value)
    return data


def check_regular(path, limit: int, **kwargs) -> None:
    """``SceneError`` unless ``path`` is a readable regular file of at most ``limit`` bytes."""
    os.close(open_regular(path, limit, **kwargs))


# -- writing ---------------------------------------------------------------------------------
_USD_REASON = re.compile(r"'([^']*(?:No space left|Read-only|Permission denied|Input/output|"
                         r"Disk quota|File too large|error)[^']*)'", re.IGNORECASE)


def _reason(exc: BaseException) -> tuple[str, int | None]:
    if isinstance(exc, OSError):
        return exc.strerror or str(exc), exc.errno
    text = str(exc)
    found = _USD_REASON.findall(text)
    reason = found[-1] if found else (text.strip().splitlines() or ["unknown error"])[0]
    for code in (errnos.ENOSPC, errnos.EROFS, errnos.EACCES, errnos.EIO, errnos.EDQUOT,
                 errnos.EFBIG):
        if os.strerror(code).lower() in text.lower():
            return os.strerror(code), code
    return reason.split(": ")[-1] if ": " in reason else reason, None


def is_usd_error(exc: BaseException) -> bool:
    """An OpenUSD ``Tf.ErrorException`` (checked by name: pxr need not be imported)."""
    return type(exc).__name__ == "ErrorException" and type(exc).__module__.startswith("pxr")


@contextmanager
def output_errors(path):
    """Turn an ``OSError`` (or an OpenUSD error) while writing ``path`` into ``OutputError``."""
    try:
        yield
    except OutputError:
        raise
    except Exception as exc:  # noqa: BLE001 (OSError and Tf.ErrorException)
        if not (isinstance(exc, OSError) or is_usd_error(exc)):
            raise
        reason, code = _reason(exc)
        where = getattr(exc, "filename", None) or path
        raise OutputError(where, reason, code) from None


def partial_path(path: Path) -> Path:
    """The file written beside ``path`` before it is renamed into place: ``.NAME.partial``."""
    return path.with_name(f".{path.name}.partial")


def remove_quietly(path: Path) -> None:
    try:
        Path(path).unlink(missing_ok=True)
    except OSError:
        pass


def atomic_write(path, write, *, durable: bool = False, tmp: Path | None = None) -> None:
    """Write ``path`` whole: ``write(file)`` into ``tmp`` (default ``.NAME.partial``), then
    rename it into place (after ``fsync`` when ``durable``). The partial file never stays;
    write errors raise ``OutputError``."""
    path = Path(path)
    tmp = partial_path(path) if tmp is None else tmp
    try:
        with output_errors(path):
            with open(tmp, "wb") as f:
                write(f)
                f.flush()
                if durable:
                    os.fsync(f.fileno())
            os.replace(tmp, path)
    except BaseException:
        remove_quietly(tmp)
        raise


def fsync_path(path) -> None:
    """Flush a written file (or a folder's entries) to the disk."""
    with output_errors(path):
        fd = os.open(os.fspath(path), os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
