"""Crash-safe file writing, the same for every file the tool writes (C3D outputs, reports, prior
caches, evaluation results, batch reports).

``check_destination(path, ...)`` refuses, before any work, a destination that must not or cannot
be written: an empty name, a folder, a device, FIFO or socket (never replaced, even when asked),
an existing file or a dangling symbolic link unless ``overwrite``, a missing or read-only folder.
``write_atomic(path, data, ...)`` checks again (the work may have taken minutes) and writes through
``atomic_write``: a temporary file ``.<name>.mocap-gapfill-<pid>.tmp`` in the target folder, fsynced,
then ``os.replace``, so the destination is either untouched or complete. The temporary file is
removed on every error path, KeyboardInterrupt and SIGTERM included; ``clean_stale_temps`` removes
those of killed processes (nothing can run on SIGKILL), and every write calls it for its folder.
A new file gets the umask's mode, a replaced one keeps its own. Failures raise ``WriteError``
(a ``ValueError``) with one line naming the file.
"""
from __future__ import annotations

import os
import re
import signal
import stat
import threading
from typing import Callable, Iterable

API_HINT = "pass overwrite=True to replace it"
CLI_HINT = "pass --overwrite to replace it"
_TEMP = re.compile(r"\..+\.mocap-gapfill-(\d+)(?:-\d+)?\.tmp")


class WriteError(ValueError):
    """A destination refused or a write that failed; the message is one line naming the file."""


def same_file(a: str, b: str | None) -> bool:
    """True when a and b name the same file (by inode where both exist, else by absolute path)."""
    if not b:
        return False
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


def check_destination(path: str | os.PathLike, *, overwrite: bool = False, what: str = "output",
                      hint: str = API_HINT, source: str | None = None) -> str:
    """The absolute path to write ``path`` to, or ``WriteError`` saying why it must not be written.

    Only regular files are ever replaced (a symbolic link to one replaces the link), and only with
    ``overwrite``; ``source`` (the input) is named as such when it is the destination."""
    path = os.fspath(path)
    if not path:
        raise WriteError(f"no file name given for the {what}")
    out = os.path.abspath(path)
    try:
        link = os.lstat(out)
    except FileNotFoundError:
        link = None
    except OSError as error:
        raise WriteError(f"{path}: cannot use as the {what} ({error.strerror or error})") from None
    if link is not None:
        try:
            mode = os.stat(out).st_mode
        except OSError:  # a dangling symbolic link: os.replace would replace the link itself
            mode = None
        if mode is not None and stat.S_ISDIR(mode):
            raise WriteError(f"{path}: the {what} is a folder, not a regular file; not replaced")
        if mode is not None and not stat.S_ISREG(mode):
            raise WriteError(f"{path}: the {what} is not a regular file; not replaced")
        if not overwrite:
            kind = ("is the source file" if same_file(out, source) else
                    "exists (a dangling symbolic link)" if mode is None else "exists")
            raise WriteError(f"{path}: the {what} {kind}; not replaced ({hint})")
    folder = os.path.dirname(out)
    if not os.path.isdir(folder):
        raise WriteError(f"{path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise WriteError(f"{path}: cannot write in folder {folder}")
    return out


def write_atomic(path: str | os.PathLike, data: bytes | str | Iterable, *, overwrite: bool = False,
                 what: str = "output", hint: str = API_HINT) -> list[str]:
    """Check ``path`` (``check_destination``) and write ``data`` (bytes, text as UTF-8, or an
    iterable of byte-like parts) atomically; returns notes (temporary files of killed runs removed)."""
    out = check_destination(path, overwrite=overwrite, what=what, hint=hint)
    if isinstance(data, str):
        data = [data.encode("utf-8")]
    elif isinstance(data, (bytes, bytearray, memoryview)):
        data = [data]
    return atomic_write(out, list(data))


def _pid_alive(pid: int) -> bool:
    if os.name == "nt":  # os.kill(pid, 0) would terminate the process on Windows
        import ctypes

        handle = ctypes.windll.kernel32.OpenProcess(0x1000, False, pid)  # PROCESS_QUERY_LIMITED_INFORMATION
        if not handle:
            return False
        code = ctypes.c_ulong()
        ctypes.windll.kernel32.GetExitCodeProcess(handle, ctypes.byref(code))
        ctypes.windll.kernel32.CloseHandle(handle)
        return code.value == 259  # STILL_ACTIVE
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: alive, another user's
        return True
    return True


def is_stale_temp(name: str) -> bool:
    """True for the name of a temporary file of a write whose process no longer runs."""
    match = _TEMP.fullmatch(name)
    return bool(match) and int(match.group(1)) != os.getpid() and not _pid_alive(int(match.group(1)))


def clean_stale_temps(folder: str, also: Callable[[str], bool] | None = None) -> list[str]:
    """Remove the temporary files that a killed write (its process no longer running) left in
    ``folder``, and the regular files whose name ``also`` accepts; returns their names."""
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        if is_stale_temp(entry.name) or (also is not None and also(entry.name)
                                         and entry.is_file(follow_symlinks=False)):
            try:
                os.unlink(entry.path)
                removed.append(entry.name)
            except OSError:
                pass
    return removed


def _create_temp(out: str) -> tuple[int, str]:
    """An exclusive new file ``.<name>.mocap-gapfill-<pid>.tmp`` beside ``out``, created with mode
    0666 so the umask applies as to any new file."""
    folder, name = os.path.split(out)
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    for k in range(100):
        temp = os.path.join(folder, f".{name}.mocap-gapfill-{os.getpid()}{f'-{k}' if k else ''}.tmp")
        try:
            return os.open(temp, flags, 0o666), temp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name beside {out}")


class _Terminated(BaseException):
    """SIGTERM during a write: unwinds like KeyboardInterrupt so the temporary file is removed."""


class _TerminateAfterCleanup:
    """While active, SIGTERM (when nobody else handles it) raises ``_Terminated`` -- held back
    until ``arm()`` (the temporary file's name is known) -- and once the block's cleanup has run the
    process ends by the signal, as it would have."""

    def __init__(self) -> None:
        self.active = self.armed = self.pending = False

    def _handler(self, signum, frame) -> None:
        if self.armed:
            raise _Terminated()
        self.pending = True

    def arm(self) -> None:
        self.armed = True
        if self.pending:
            raise _Terminated()

    def __enter__(self) -> "_TerminateAfterCleanup":
        self.active = (threading.current_thread() is threading.main_thread()
                       and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL)
        if self.active:
            signal.signal(signal.SIGTERM, self._handler)
        return self

    def __exit__(self, kind, error, traceback) -> None:
        if not self.active:
            return
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        if kind is _Terminated or self.pending:
            os.kill(os.getpid(), signal.SIGTERM)


def atomic_write(out: str, parts) -> list[str]:
    """Write ``parts`` (a list of byte-like parts, or a function that writes to the binary stream
    it is given) to ``out`` through a temporary file in its folder (fsynced, then
    ``os.replace``): ``out`` is either untouched or complete. No destination check (see
    ``write_atomic``). The temporary file is removed on every error path, KeyboardInterrupt and
    SIGTERM included; stale ones of killed runs are removed first. Returns notes."""
    folder = os.path.dirname(out)
    removed = clean_stale_temps(folder)
    notes = [f"removed {len(removed)} temporary file(s) left by an interrupted write"] if removed else []
    with _TerminateAfterCleanup() as terminate:
        try:
            handle, temp = _create_temp(out)
        except OSError as error:
            raise WriteError(f"{out}: cannot write in {folder} ({error.strerror or error})") from None
        try:
            terminate.arm()
            if os.path.exists(out):
                os.chmod(temp, stat.S_IMODE(os.stat(out).st_mode))
            with os.fdopen(handle, "wb") as stream:
                if callable(parts):
                    parts(stream)
                else:
                    for part in parts:
                        stream.write(part)
                stream.flush()
                os.fsync(stream.fileno())  # the bytes are on disk before the name points at them (~30 ms)
            os.replace(temp, out)
        except BaseException as error:
            try:
                os.unlink(temp)
            except OSError:
                pass
            if isinstance(error, OSError):
                raise WriteError(f"{out}: cannot write ({error.strerror or error})") from None
            raise
    return notes
