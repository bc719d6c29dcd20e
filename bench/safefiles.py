"""Writing into a run directory without following anything planted there.

The bench often runs as root (CI, lab PCs), and a run directory may be where other users
can write. Every file and link the bench puts into its run directory goes through
:class:`SafeDir`:

* A directory is opened once without following a symlink (``O_DIRECTORY | O_NOFOLLOW``)
  and kept open; the names inside it are resolved against that descriptor, never through
  a path that could be re-pointed meanwhile.
* A directory the bench creates gets mode 0700 (plus read and search for whoever
  ``bench.file_mode`` lets read the files). One that exists already must be a real
  directory of the bench's user that nobody else can write to; else the bench refuses
  with one line (:class:`UnsafeRunDir`). The run directory itself must not be a symlink;
  a symlink where a sub-directory belongs is removed and the directory made.
* Files get ``bench.file_mode`` (0600 by default) whatever the umask. A fresh file is
  created ``O_CREAT | O_EXCL | O_NOFOLLOW``; a whole file (``bench.json``, the summary,
  the plot) is written to a new temporary file beside it and renamed over its name, so a
  reader never sees half of one; a log is appended to only if it is a plain file of the
  bench's user with a single link.
* Whatever else is at a file's name (a symlink, a FIFO, a device, a hard link to a file
  elsewhere) is removed and replaced, never opened, so its target is never touched. A
  directory where a file belongs is refused.

:meth:`SafeDir.lock` takes the run directory's lock (``flock`` on ``<dir>/lock``, held for
the bench's life), which makes two benches in one directory impossible even when both
start at the same moment.
"""

from __future__ import annotations

import errno
import fcntl
import os
import re
import secrets
import stat
from typing import IO, Any, Callable

from core.clock import MonotonicClock
from core.errors import BenchError

#: The modes ``bench.file_mode`` may take: the owner reads and writes; the group, others
#: or both may be let read; nobody else writes, nothing is executable.
FILE_MODES = (0o600, 0o640, 0o604, 0o644)
FILE_MODE = 0o600
LOCK_NAME = "lock"
#: How long a bench that finds the lock taken waits for the holder to write its pid there
#: (the holder does that right after taking the lock).
HOLDER_WAIT = 1.0

_DIR_FLAGS = os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC
# O_NONBLOCK: opening a FIFO planted at a file's name must not hang the bench.
_OPEN_FLAGS = os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
_NEW_FLAGS = os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
# What opening a name that is not a plain file gives: a symlink (ELOOP), a FIFO nobody
# reads or a socket (ENXIO), a directory (EISDIR).
_NOT_A_FILE = (errno.ELOOP, errno.ENXIO, errno.EISDIR)


class UnsafeRunDir(BenchError):
    """A run directory (or a name in it) the bench will not write in; one line."""


class RunDirBusy(BenchError):
    """Another bench holds the run directory's lock."""

    def __init__(self, path: str, pid: int | None) -> None:
        super().__init__(f"a bench is already running in {path} "
                         f"(pid {pid if pid is not None else 'unknown'})")
        self.pid = pid


def file_mode(value: Any) -> int | None:
    """``bench.file_mode`` as a mode: one of :data:`FILE_MODES`, from YAML octal (``0640``)
    or octal text (``"0640"``, ``"640"``, ``"0o640"``); None if it is none of them."""
    if isinstance(value, str) and re.fullmatch(r"(0o?)?[0-7]{3}", value.strip()):
        value = int(value.strip().removeprefix("0o"), 8)
    return value if type(value) is int and value in FILE_MODES else None


def dir_mode(mode: int) -> int:
    """A directory's mode for files of ``mode``: 0700, plus read and search for whoever
    may read the files."""
    readers = mode & 0o044
    return 0o700 | readers | readers >> 2


def _plain_file(st: os.stat_result) -> bool:
    """A regular file of this user with one link: nothing planted could look like it."""
    return stat.S_ISREG(st.st_mode) and st.st_nlink == 1 and st.st_uid == os.geteuid()


def _check_dir(st: os.stat_result, path: str) -> None:
    """Refuse a directory someone else owns or can write to (one line)."""
    me = os.geteuid()
    if st.st_uid != me:
        raise UnsafeRunDir(f"run directory {path} belongs to uid {st.st_uid}, not to this "
                           f"user (uid {me}): the bench will not write in it")
    if st.st_mode & 0o022:
        who = {0o020: "its group", 0o002: "others"}.get(st.st_mode & 0o022,
                                                       "its group and others")
        raise UnsafeRunDir(f"run directory {path} can be written by {who} (mode "
                           f"{stat.S_IMODE(st.st_mode):04o}): the bench will not write in "
                           f"it (chmod go-w {path})")


def _temp_name(name: str) -> str:
    return f".{name}.{secrets.token_hex(6)}.tmp"


class SafeDir:
    """A directory held open by descriptor; files and links made in it by name only
    (``name`` never holds a ``/``). Use :meth:`open`, then :meth:`sub` for the
    sub-directories; close it (or use it as a context manager) when done."""

    def __init__(self, fd: int, path: str, mode: int = FILE_MODE) -> None:
        self.fd: int | None = fd
        self.path = path
        self.file_mode = mode

    # --- directories ---
    @classmethod
    def open(cls, path: str, *, mode: int = FILE_MODE) -> SafeDir:
        """The directory ``path``, made (with its parents) if missing. The parents are
        followed as they are; ``path`` itself must not be a symlink. Errors are one-line
        :class:`~core.errors.BenchError`\\ s."""
        path = os.path.abspath(path)
        parent, name = os.path.split(path)
        try:
            os.makedirs(parent, exist_ok=True)
            parent_fd = os.open(parent, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
        except OSError as e:
            # makedirs says "File exists" of a parent that is a file
            why = f"{parent} is not a directory" if isinstance(e, FileExistsError) else \
                e.strerror
            raise BenchError(f"cannot create run directory {path}: {why}") from None
        try:
            return cls(_open_dir(parent_fd, name, path, dir_mode(mode), replace=False),
                       path, mode)
        finally:
            os.close(parent_fd)

    def sub(self, name: str) -> SafeDir:
        """The sub-directory ``name``, made if missing; a symlink there is replaced."""
        return SafeDir(_open_dir(self._fd, name, self.join(name), dir_mode(self.file_mode),
                                 replace=True), self.join(name), self.file_mode)

    def join(self, name: str) -> str:
        return os.path.join(self.path, name)

    def names(self) -> list[str]:
        return os.listdir(self._fd)

    # --- files ---
    def create(self, name: str, mode: str = "wb", **kwargs: Any) -> IO:
        """A fresh, empty file ``name`` opened for writing (``open``'s ``mode`` and
        keywords); whatever was at the name is removed first, never opened."""
        return os.fdopen(self._new_file(name, os.O_WRONLY), mode, **kwargs)

    def append(self, name: str, mode: str = "ab", **kwargs: Any) -> IO:
        """The file ``name`` opened for appending, made if missing; anything there that is
        not a plain file of this user's is replaced by an empty file."""
        return os.fdopen(self._open_own(name, os.O_WRONLY | os.O_APPEND), mode, **kwargs)

    def write_atomic(self, name: str, content: bytes | Callable[[IO[bytes]], None]) -> None:
        """Replace ``name`` by a file holding ``content`` (bytes, or what a function writes
        to the binary file it is given): written to a fresh temporary file beside it and
        renamed over the name, which replaces a symlink there rather than following it."""
        tmp = _temp_name(name)
        fd = os.open(tmp, os.O_WRONLY | _NEW_FLAGS, self.file_mode, dir_fd=self._fd)
        try:
            os.fchmod(fd, self.file_mode)
            with os.fdopen(fd, "wb") as f:
                if callable(content):
                    content(f)
                else:
                    f.write(content)
            self._rename(tmp, name)
        except BaseException:
            self.unlink(tmp)
            raise

    def read(self, name: str, limit: int = 1 << 20) -> bytes | None:
        """Up to ``limit`` bytes of the plain file ``name``; None if it is missing or is
        anything else (a symlink is not followed)."""
        try:
            fd = os.open(name, os.O_RDONLY | _OPEN_FLAGS, dir_fd=self._fd)
        except OSError as e:
            if e.errno in _NOT_A_FILE or e.errno == errno.ENOENT:
                return None
            raise
        with os.fdopen(fd, "rb") as f:
            return f.read(limit) if stat.S_ISREG(os.fstat(fd).st_mode) else None

    def symlink(self, target: str, name: str) -> None:
        """Make ``name`` a symlink to ``target``, atomically replacing whatever is there
        (a link planted there included) without following it."""
        tmp = _temp_name(name)
        os.symlink(target, tmp, dir_fd=self._fd)
        try:
            self._rename(tmp, name)
        except BaseException:
            self.unlink(tmp)
            raise

    def unlink(self, name: str) -> bool:
        """Remove ``name`` (a symlink itself, not its target); False if it was not there.
        A directory there is refused (:class:`UnsafeRunDir`)."""
        try:
            os.unlink(name, dir_fd=self._fd)
        except FileNotFoundError:
            return False
        except IsADirectoryError:
            raise self._a_directory(name) from None
        return True

    # --- the lock ---
    def lock(self, name: str = LOCK_NAME) -> RunLock:
        """Take the directory's lock or raise :class:`RunDirBusy` naming the holder's pid."""
        # Two benches starting together must agree on one lock file: replacing a planted
        # one is serialised on the directory itself, so one cannot unlink the other's.
        fcntl.flock(self._fd, fcntl.LOCK_EX)
        try:
            fd = self._open_own(name, os.O_RDWR)
        finally:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = _holder(fd, MonotonicClock())
            os.close(fd)
            raise RunDirBusy(self.path, pid) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        return RunLock(fd)

    # --- the descriptor ---
    @property
    def _fd(self) -> int:
        if self.fd is None:
            raise ValueError(f"{self.path}: directory closed")
        return self.fd

    def _open_own(self, name: str, flags: int) -> int:
        """``name`` opened with ``flags``, made if missing, when it is a plain file of this
        user's; anything else there is replaced by a new empty file (:meth:`_new_file`)."""
        try:
            fd = os.open(name, flags | os.O_CREAT | _OPEN_FLAGS, self.file_mode,
                         dir_fd=self._fd)
        except OSError as e:
            if e.errno not in _NOT_A_FILE:
                raise
            return self._new_file(name, flags)
        if not _plain_file(os.fstat(fd)):
            os.close(fd)
            return self._new_file(name, flags)
        os.set_blocking(fd, True)
        os.fchmod(fd, self.file_mode)
        return fd

    def _new_file(self, name: str, flags: int) -> int:
        """A new empty file at ``name``, mode :attr:`file_mode`; what was there is removed."""
        self.unlink(name)
        fd = os.open(name, flags | _NEW_FLAGS, self.file_mode, dir_fd=self._fd)
        os.fchmod(fd, self.file_mode)  # exactly the mode, whatever the umask
        return fd

    def _rename(self, tmp: str, name: str) -> None:
        try:
            os.replace(tmp, name, src_dir_fd=self._fd, dst_dir_fd=self._fd)
        except IsADirectoryError:
            raise self._a_directory(name) from None

    def _a_directory(self, name: str) -> UnsafeRunDir:
        return UnsafeRunDir(f"{self.join(name)} is a directory, where the bench writes a "
                            "file")

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def __enter__(self) -> SafeDir:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # a directory left open by an error on the way
        self.close()


class RunLock:
    """A run directory's lock, held until :meth:`release` (or the process's end: the
    kernel drops an ``flock`` with the last descriptor, so a killed bench leaves none)."""

    def __init__(self, fd: int) -> None:
        self._fd: int | None = fd

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> RunLock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def _holder(fd: int, clock: MonotonicClock) -> int | None:
    """The pid the lock's holder wrote into the lock file (it may be a moment late)."""
    deadline = clock.now() + HOLDER_WAIT
    while True:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        if text.isdigit():
            return int(text)
        if clock.now() > deadline:
            return None
        clock.sleep(0.01)


def _open_dir(parent_fd: int, name: str, path: str, mode: int, *, replace: bool) -> int:
    """The directory ``name`` under ``parent_fd``, made with ``mode`` if missing (its mode
    set exactly), else checked (:func:`_check_dir`). A symlink there is replaced by a new
    directory when ``replace``, else refused; anything else that is not a directory is
    refused."""
    replaced = False
    while True:
        try:
            os.mkdir(name, mode, dir_fd=parent_fd)
            made = True
        except FileExistsError:
            made = False
        except OSError as e:
            raise BenchError(f"cannot create run directory {path}: {e.strerror}") from None
        try:
            fd = os.open(name, _DIR_FLAGS, dir_fd=parent_fd)
        except OSError as e:
            if e.errno not in (errno.ELOOP, errno.ENOTDIR):
                raise BenchError(f"cannot open run directory {path}: {e.strerror}") \
                    from None
            if not stat.S_ISLNK(os.lstat(name, dir_fd=parent_fd).st_mode):
                raise BenchError(f"cannot create run directory {path}: a file of that name "
                                 "is in the way") from None
            if not replace or replaced:
                raise UnsafeRunDir(f"run directory {path} is a symlink: the bench does not "
                                   "follow one there (name the directory itself)") from None
            os.unlink(name, dir_fd=parent_fd)  # a planted link: removed, never followed
            replaced = True
            continue
        try:
            if made:
                os.fchmod(fd, mode)
            else:
                _check_dir(os.fstat(fd), path)
        except BaseException:
            os.close(fd)
            raise
        return fd


def publish_link(target: str, path: str) -> None:
    """Make ``path`` a symlink to ``target`` (:meth:`SafeDir.symlink`), in its directory
    opened safely (made 0700 if missing)."""
    with SafeDir.open(os.path.dirname(path)) as d:
        d.symlink(target, os.path.basename(path))
