"""The run folder: the files a run owns, one run at a time, and the output path checked first.

Layout of ``DIR`` for a scene named ``N`` (``RUN_FILES``, ``stage_files``): ``run.json``,
``series.csv`` (``series.csv.partial`` while running), ``checkpoint.npz``, ``energy.png``,
``N.usd`` with ``N_clips/`` (``manifest.usda``, ``chunk_*.usdc``), ``N.pvd`` with
``vtk/frame_*.vtu``, the pictures of ``warp-fvm render`` (``frame_NNNN_FIELD.png``) and the
partial files of each (``.NAME.partial``...). ``remove_run`` deletes exactly these files (and
the two sub-folders when they are left empty), nothing else.

One run per folder: ``RunLock`` holds ``DIR/.warp-fvm.lock`` (pid, host, command, start time)
for as long as a run or a resume writes there, with ``flock`` (the kernel drops it when the
process dies, however it dies). A second run finds it held: ``SceneError`` naming the holder.
A lock file left by a dead process (SIGKILL, power loss) is taken over with a warning.
"""

from __future__ import annotations

import datetime
import errno
import fcntl
import json
import logging
import os
import re
import socket
from pathlib import Path

from .. import interrupts
from ..errors import OutputError, SceneError
from .safefile import MAX_RUN_INFO_BYTES, output_errors, read_regular, remove_quietly

log = logging.getLogger("warp_fvm")

LOCK_FILE = ".warp-fvm.lock"
RUN_FILES = ("run.json", "series.csv", "series.csv.partial", "checkpoint.npz", "energy.png")
PICTURE = re.compile(r"frame_\d{4,}_(energy|von_mises|det_f)\.png")
NAME_MAX = 255  # bytes in one path component (Linux, macOS, Windows)
PATH_MAX = 3900  # bytes of the folder's absolute path (leaves room for the files inside)


# -- files a run owns --------------------------------------------------------------------------
def _partial(name: str) -> re.Pattern:
    """The partial files of ``name``: ``.NAME.partial``, ``.STEM.partial.SUFFIX`` (the USD writer
    keeps the suffix last), and OpenUSD's own temporary file beside the one it writes
    (``.STEM.partial.XXXXXX``)."""
    stem, dot, suffix = name.rpartition(".")
    if not dot:
        stem, suffix = name, ""
    tail = rf"(\.{re.escape(suffix)})?" if suffix else ""
    return re.compile(rf"\.{re.escape(stem)}{tail}\.partial(\..+)?")


def stage_names(folder: Path) -> set[str]:
    """Names of the runs whose files are in ``folder``: the scene of its run.json, the stem of
    every ``N.usd`` beside an ``N_clips/manifest.usda`` and of every ``N.pvd`` beside ``vtk/``."""
    names = set()
    try:  # (a FIFO or an endless file as run.json is no run's: skipped, never read)
        info = json.loads(read_regular(folder / "run.json", MAX_RUN_INFO_BYTES, what="run.json"))
        name = info["scene"]["name"]
        if isinstance(name, str) and safe_name(name):
            names.add(name)
    except (SceneError, OSError, ValueError, KeyError, TypeError, RecursionError):
        pass
    try:
        for p in folder.iterdir():
            ours = ((p.suffix == ".usd" and (folder / f"{p.stem}_clips" / "manifest.usda")
                     .is_file()) or (p.suffix == ".pvd" and (folder / "vtk").is_dir()))
            if ours and safe_name(p.stem):
                    names.add(p.stem)
    except OSError:
        pass
    return names


def owned_files(folder: Path, names=()) -> list[Path]:
    """Every file of the layout (of the runs ``names``, plus those ``stage_names`` finds) that
    exists in ``folder``; the lock file excluded."""
    folder = Path(folder)
    names = set(names) | stage_names(folder)
    top = set(RUN_FILES) | {f"{n}.{ext}" for n in names for ext in ("usd", "pvd")}
    partials = [_partial(f) for f in top]
    found = []
    try:
        entries = list(folder.iterdir())
    except OSError:
        return []
    for p in entries:
        if p.name in top or PICTURE.fullmatch(p.name) or any(r.fullmatch(p.name)
                                                                for r in partials):
            if not p.is_dir():
                found.append(p)
    for sub, pattern in ([(folder / f"{n}_clips", re.compile(
            r"(\.)?(manifest\.usda|chunk_\d+\.usdc)(\.partial.*)?")) for n in names]
            + [(folder / "vtk", re.compile(r"(\.)?frame_\d+\.vtu(\.partial)?"))]):
        try:
            found += [p for p in sub.iterdir() if pattern.fullmatch(p.name) and not p.is_dir()]
        except OSError:
            pass
    return sorted(found)


def holds_run(folder: Path, names=()) -> list[Path]:
    """The layout's files in ``folder`` (empty: no run there)."""
    return owned_files(folder, names) if Path(folder).is_dir() else []


def remove_run(folder: Path, names=(), keep=()) -> None:
    """Delete the layout's files in ``folder`` (except the names in ``keep``), and its
    ``vtk/`` and ``N_clips/`` folders once empty."""
    folder = Path(folder)
    names = set(names) | stage_names(folder)
    for p in owned_files(folder, names):
        if p.name not in keep:
            with output_errors(p):
                p.unlink(missing_ok=True)
    for sub in [folder / "vtk"] + [folder / f"{n}_clips" for n in names]:
        try:
            sub.rmdir()
        except OSError:
            pass


def is_partial(path: Path) -> bool:
    """A file written beside its target before the rename (``.NAME.partial``...), which a
    killed writer leaves behind; series.csv.partial, the live file of series.csv, is not."""
    return path.name.startswith(".") and ".partial" in path.name


def remove_partials(folder: Path, names=()) -> None:
    """Delete the partial files a killed writer left (``is_partial``)."""
    for p in owned_files(folder, names):
        if is_partial(p):
            remove_quietly(p)


# -- names and paths -----------------------------------------------------------------------------
MAX_NAME_LENGTH = 100  # a scene name: its files (N_clips/.chunk_00000.usdc.partial.usdc) fit


def safe_name(name: str) -> bool:
    """A scene name usable as a file name: letters, digits, '_', '.', '-'; not starting with
    '.' (so never '.' or '..'); at most ``MAX_NAME_LENGTH`` characters."""
    return (bool(re.fullmatch(r"[A-Za-z0-9_.-]+", name)) and not name.startswith(".")
            and len(name) <= MAX_NAME_LENGTH)


def check_out_dir(path, key: str = "--out") -> Path:
    """``SceneError`` (``key``) unless ``path`` can be the output folder: not empty, within the
    length limits, not an existing file, under no file, and writable (its nearest existing
    folder). Nothing is created."""
    text = os.fspath(path)
    if not text.strip():
        raise SceneError("must name a folder", key, None, text)
    if "\x00" in text:
        raise SceneError("may not contain a NUL character", key, None, text)
    p = Path(text)
    for part in p.parts:
        if len(os.fsencode(part)) > NAME_MAX:
            raise SceneError(f"has a name longer than {NAME_MAX} bytes", key, None, text)
    if len(os.fsencode(os.path.abspath(text))) > PATH_MAX:
        raise SceneError(f"is longer than {PATH_MAX} bytes", key, None, text)
    if p.exists() and not p.is_dir():
        raise SceneError("exists and is not a folder", key, None, text)
    if p.is_symlink() and not p.exists():
        raise SceneError("is a broken symbolic link", key, None, text)
    ancestor = Path(os.path.abspath(text))
    while not ancestor.exists():
        if ancestor.is_symlink():
            raise SceneError(f"cannot be created: {ancestor} is a broken symbolic link", key,
                             None, text)
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise SceneError(f"cannot be created: {ancestor} is a file", key, None, text)
    try:
        read_only = bool(os.statvfs(ancestor).f_flag & os.ST_RDONLY)
    except OSError:
        read_only = False
    if read_only:
        raise SceneError(f"is on a read-only file system ({ancestor})", key, None, text)
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise SceneError(f"is not writable ({ancestor}: permission denied)", key, None, text)
    return p


# -- the lock ----------------------------------------------------------------------------------
def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _describe(holder: dict) -> str:
    text = f"pid {holder.get('pid', '?')} on host {holder.get('host', '?')}"
    if holder.get("command"):
        text += f", warp-fvm {holder['command']}"
    if holder.get("started"):
        text += f" since {holder['started']}"
    return text


class RunLock:
    """``DIR/.warp-fvm.lock`` for one ``command`` (``run``, ``resume``): ``acquire()`` creates the
    folder if needed and takes the lock, or raises ``SceneError`` naming the holder;
    ``release()`` removes it (and the folder, if this lock created it and it is empty)."""

    def __init__(self, folder, command: str = "run"):
        self.folder, self.command = Path(folder), command
        self.path = self.folder / LOCK_FILE
        self.fd: int | None = None
        self.created = False

    def __enter__(self) -> "RunLock":
        with interrupts.critical():  # a signal never leaves a half-taken lock
            self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def _info(self) -> bytes:
        return json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                           "command": self.command,
                           "started": datetime.datetime.now().isoformat(timespec="seconds")
                           }).encode()

    @staticmethod
    def _read(fd: int) -> dict:
        try:
            data = json.loads(os.pread(fd, 4096, 0) or b"{}")
            return data if isinstance(data, dict) else {}
        except (OSError, ValueError, RecursionError):
            return {}

    def acquire(self) -> None:
        self.created = not self.folder.exists()
        with output_errors(self.folder):
            self.folder.mkdir(parents=True, exist_ok=True)
        try:
            while True:
                with output_errors(self.path):
                    fd = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0),
                                 0o644)
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    holder = self._read(fd)
                    os.close(fd)
                    raise SceneError(f"is in use by another run ({_describe(holder)}): wait for "
                                     f"it to end, or choose another folder",
                                     str(self.folder)) from None
                except OSError as exc:  # no flock on this file system: pid and host decide
                    if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.EINVAL,
                                         errno.ENOSYS):
                        os.close(fd)
                        raise OutputError(self.path, exc.strerror or str(exc), exc.errno) \
                            from None
                    self._without_flock(fd)
                try:
                    same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
                except FileNotFoundError:
                    same = False
                if same:
                    break
                os.close(fd)  # the holder removed the file as we opened it: take the new one
            old = self._read(fd)
            if old and old.get("pid") != os.getpid():
                log.warning("%s: taking over the lock of a run that is no longer running (%s)",
                            self.folder, _describe(old))
            with output_errors(self.path):
                os.ftruncate(fd, 0)
                os.pwrite(fd, self._info(), 0)
            self.fd = fd
        except BaseException:
            if self.created:
                try:
                    self.folder.rmdir()
                except OSError:
                    pass
            raise

    def _without_flock(self, fd: int) -> None:
        old = self._read(fd)
        if old and old.get("pid") != os.getpid() and (
                old.get("host") != socket.gethostname() or _alive(int(old.get("pid", 0)))):
            os.close(fd)
            raise SceneError(f"is in use by another run ({_describe(old)}; this file system has "
                             f"no locks: remove {LOCK_FILE} if that run is gone)",
                             str(self.folder)) from None

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            if os.stat(self.path).st_ino == os.fstat(self.fd).st_ino:
                self.path.unlink()
        except OSError:
            pass
        os.close(self.fd)
        self.fd = None
        if self.created:
            try:
                self.folder.rmdir()  # only when nothing else was written
            except OSError:
                pass
