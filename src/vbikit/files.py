"""Files: durable atomic writes, result sets, output-folder locks, input checks, runtime folders.

- :func:`atomic_write_text` writes to a temporary name in the target folder,
  flushes it to the disk (``fsync``), gives it the usual mode (``0o666``
  less the umask) and renames it over the target, then syncs the folder: a
  reader never sees a half-written file, and after a power loss the file is
  the old one or the new one, never empty.
- :class:`FileSet` writes the files of one run as a set: into a staging folder
  first, moved into place only once every file is written, then
  ``manifest.json`` (names, sizes, SHA-256) last. A run that fails while
  writing (a full disk) leaves the previous set untouched.
  A set replaces the previous one whole: files the previous manifest
  listed that the new set does not hold (the plots of an earlier run with
  other options) are removed; files no manifest listed (the user's own, a
  study's definition and chunks, an optimisation's checkpoint) are kept.
- :func:`lock_folder` takes an exclusive lock on an output folder
  (``fcntl.flock`` on ``DIR/.vbikit.lock``, released by the kernel if the
  process dies); a second writer is refused with :class:`LockError` naming
  the holder. The lock file is never opened through a link: a symbolic
  link, a hard link, a pipe or another user's file planted under its name
  is refused, not written to.
- :func:`read_text_input` reads an input file the user named, refusing
  folders, devices, non-UTF-8 text and oversized inputs in one line.
- :func:`configure_runtime_dirs` points numba's cache and matplotlib's config
  folder at writable per-user places when the defaults are not writable (a
  read-only install, an unwritable HOME).
"""

from __future__ import annotations

import contextlib
import errno
import getpass
import hashlib
import json
import math
import os
import shutil
import socket
import stat
import sys
import tempfile
import time
from pathlib import Path

from .errors import VbikitError

__all__ = [
    "LockError",
    "InputFileError",
    "NonFiniteError",
    "atomic_write_text",
    "default_file_mode",
    "atomic_open",
    "write_json",
    "first_nonfinite",
    "encode_infinite",
    "strict_json_dumps",
    "FileSet",
    "FolderLock",
    "lock_folder",
    "LOCK_NAME",
    "MANIFEST_NAME",
    "previous_set",
    "read_text_input",
    "check_input_file",
    "MAX_TEXT_INPUT",
    "available_memory",
    "format_bytes",
    "configure_runtime_dirs",
]

#: Name of the lock file in a locked output folder (removed when the lock is released).
LOCK_NAME = ".vbikit.lock"
#: Name of the manifest a :class:`FileSet` writes last.
MANIFEST_NAME = "manifest.json"
#: Largest text input (config, study file) read, bytes.
MAX_TEXT_INPUT = 64 * 2**20


class LockError(VbikitError):
    """An output folder is locked by another running vbikit process (the message names it)."""


class InputFileError(VbikitError, ValueError):
    """An input file is missing, a folder, a device, too large or not UTF-8 text."""


class NonFiniteError(VbikitError, ArithmeticError):
    """A result is NaN or infinite (the message names the value and its cause)."""


# ---------------------------------------------------------------- durable writes

def default_file_mode() -> int:
    """The mode a new file gets from ``open``: ``0o666`` less the process umask.

    Returns
    -------
    int
        File mode bits (e.g. ``0o644`` under umask 022).
    """
    return 0o666 & ~_umask()


def _umask() -> int:
    """The process umask, read without changing it where the system allows."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o022)  # pragma: no cover - systems without /proc
    os.umask(old)
    return old


def _fsync_dir(folder: Path) -> None:
    """Flush a folder's entries (a rename) to the disk; a no-op where folders cannot be opened."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - file systems that do not sync folders
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_open(path, mode: str = "w"):
    """Open a temporary file beside ``path``; on a clean exit it is synced and renamed to ``path``.

    Parameters
    ----------
    path : str or os.PathLike
        The file to (re)place; its folder is created if needed.
    mode : {"w", "wb"}
        Text (UTF-8, no newline translation) or binary.

    Returns
    -------
    context manager
        Yields the open file. On an exception the temporary file is removed
        and ``path`` is left as it was.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode = {mode!r} must be 'w' or 'wb'")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        kw = {"encoding": "utf-8", "newline": ""} if mode == "w" else {}
        with os.fdopen(fd, mode, **kw) as f:
            yield f
            f.flush()
            os.fchmod(f.fileno(), default_file_mode())
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as e:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if e.filename is None:  # a failed write names no file: name the one being written
            raise OSError(e.errno, e.strerror or str(e), str(path)) from None
        raise
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically and durably.

    Parameters
    ----------
    path : str or os.PathLike
        Target file; written through a temporary file in the same folder,
        flushed to the disk, given mode ``0o666`` less the umask, renamed.
    text : str
        The content.

    Returns
    -------
    None
    """
    with atomic_open(path) as f:
        f.write(text)


def first_nonfinite(obj, prefix: str = ""):
    """The first NaN or infinite number in a nested mapping/sequence, as ``(dotted key, value)``.

    Parameters
    ----------
    obj : dict, list, tuple, number or numpy array
        The structure to search (strings, bools and None are skipped).
    prefix : str
        Key path of ``obj`` itself.

    Returns
    -------
    tuple (str, float) or None
        Where the first non-finite value is, or None if all are finite.
    """
    if isinstance(obj, dict):
        for k, v in obj.items():
            hit = first_nonfinite(v, f"{prefix}.{k}" if prefix else str(k))
            if hit:
                return hit
        return None
    if isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            hit = first_nonfinite(v, f"{prefix}[{i}]")
            if hit:
                return hit
        return None
    if hasattr(obj, "dtype") and getattr(obj, "ndim", 0) > 0:
        return first_nonfinite(obj.tolist(), prefix)
    if isinstance(obj, (bool, str, bytes)) or obj is None:
        return None
    try:
        v = float(obj)
    except (TypeError, ValueError):
        return None
    return None if math.isfinite(v) else (prefix or "value", v)


def encode_infinite(obj):
    """An input mapping with every infinite number written as the string ``"inf"`` or ``"-inf"``.

    An infinite support stiffness (an ideal pin or clamp, ``k_t = inf``) is a
    legitimate input, not a result: settings blocks pass through this before
    they are written as JSON or TOML, and :func:`config.from_dict` reads the
    strings back. NaN is left as it is (no valid input holds one, and the
    strict writers refuse it).

    Parameters
    ----------
    obj : dict, list, tuple, number, numpy array or other
        A JSON-ready structure (tuples become lists, numpy arrays lists).

    Returns
    -------
    object
        A copy with ``+inf`` -> ``"inf"`` and ``-inf`` -> ``"-inf"``; everything else unchanged.
    """
    if isinstance(obj, dict):
        return {k: encode_infinite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [encode_infinite(v) for v in obj]
    if hasattr(obj, "dtype") and getattr(obj, "ndim", 0) > 0:
        return encode_infinite(obj.tolist())
    if isinstance(obj, float) or (hasattr(obj, "dtype") and getattr(obj, "ndim", None) == 0
                                  and getattr(obj.dtype, "kind", "") == "f"):
        v = float(obj)
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
    return obj


def strict_json_dumps(obj, **kw) -> str:
    """``json.dumps`` that never writes ``NaN`` or ``Infinity`` (which strict JSON parsers refuse).

    Parameters
    ----------
    obj : JSON-ready object
        Finite numbers only (encode infinite inputs with :func:`encode_infinite` first).
    **kw
        Passed to :func:`json.dumps` (``indent``, ``sort_keys``, ...).

    Returns
    -------
    str

    Raises
    ------
    NonFiniteError
        ``obj`` holds a NaN or an infinity (the message names where).
    """
    hit = first_nonfinite(obj)
    if hit:
        raise NonFiniteError(f"{hit[0]} = {hit[1]!r} is not a finite number; not written")
    return json.dumps(obj, allow_nan=False, **kw)


def write_json(path, obj) -> None:
    """Write ``obj`` as strict JSON (no NaN or Infinity), atomically and durably.

    Parameters
    ----------
    path : str or os.PathLike
        Target file.
    obj : JSON-ready object
        Mappings, sequences, strings, finite numbers, bools, None.

    Returns
    -------
    None

    Raises
    ------
    NonFiniteError
        If ``obj`` holds a NaN or an infinity (nothing is written).
    """
    hit = first_nonfinite(obj)
    if hit:
        raise NonFiniteError(f"{Path(path).name}: {hit[0]} = {hit[1]!r} is not a finite number; not written")
    atomic_write_text(path, json.dumps(obj, indent=2, allow_nan=False) + "\n")


# ---------------------------------------------------------------- result sets

class FileSet:
    """The result files of one run, written as a set (a staging folder, moved in, manifest last).

    Parameters
    ----------
    folder : str or os.PathLike
        The output folder (created).

    Use it as a context manager: files are written with :meth:`write_text`,
    or by any writer given :meth:`path`; a clean exit calls :meth:`commit`,
    an exception :meth:`discard` (the folder keeps its previous files).
    """

    def __init__(self, folder):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.staging = Path(tempfile.mkdtemp(dir=self.folder, prefix=".staging-"))
        self.names: list[str] = []

    def path(self, name: str) -> Path:
        """Where to write the set's file ``name`` (inside the staging folder).

        Parameters
        ----------
        name : str
            A plain file name (no folder part).

        Returns
        -------
        pathlib.Path
        """
        if Path(name).name != name or name in ("", ".", "..", MANIFEST_NAME):
            raise ValueError(f"{name!r} is not a file name a set can hold")
        if name not in self.names:
            self.names.append(name)
        return self.staging / name

    def write_text(self, name: str, text: str) -> None:
        """Write the set's file ``name`` (UTF-8 text).

        Parameters
        ----------
        name : str
            A plain file name.
        text : str
            The content.

        Returns
        -------
        None
        """
        atomic_write_text(self.path(name), text)

    def write_json(self, name: str, obj) -> None:
        """Write the set's file ``name`` as strict JSON (see :func:`write_json`).

        Parameters
        ----------
        name : str
            A plain file name.
        obj : JSON-ready object
            Must hold finite numbers only.

        Returns
        -------
        None
        """
        write_json(self.path(name), obj)

    def commit(self) -> Path:
        """Move the staged files into the folder, remove the previous set's other files, write the manifest.

        The files the previous ``manifest.json`` listed and this set does not
        hold are removed (a link among them is removed, never what it points
        to); files no manifest listed are left alone.

        Returns
        -------
        pathlib.Path
            The manifest's path.
        """
        mode = default_file_mode()
        entries = []
        for name in self.names:
            p = self.staging / name
            if not p.is_file():
                raise VbikitError(f"result file {name} was not written")
            with open(p, "rb") as f:  # sync figures written by other writers too
                os.fsync(f.fileno())
                digest = hashlib.file_digest(f, "sha256").hexdigest()
            os.chmod(p, mode)
            entries.append({"name": name, "bytes": p.stat().st_size, "sha256": digest})
        manifest = self.folder / MANIFEST_NAME
        previous = previous_set(self.folder)
        manifest.unlink(missing_ok=True)  # from here until the new manifest the set is marked incomplete
        _fsync_dir(self.folder)
        for name in self.names:
            os.replace(self.staging / name, self.folder / name)
        for name in previous:  # the previous set's files this set does not replace: the set is replaced whole
            if name not in self.names:
                _remove_file(self.folder / name)
        _fsync_dir(self.folder)
        write_json(manifest, {"files": entries, "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
        self.discard()
        return manifest

    def discard(self) -> None:
        """Remove the staging folder and whatever is in it.

        Returns
        -------
        None
        """
        shutil.rmtree(self.staging, ignore_errors=True)

    def __enter__(self) -> FileSet:
        return self

    def __exit__(self, kind, value, tb) -> None:
        if kind is None:
            try:
                self.commit()
            except OSError as e:
                self.discard()
                raise VbikitError(f"{self.folder}: the results could not be moved in ({e.strerror or e}); the "
                                  "folder may hold a partial set (no manifest.json)") from None
            return
        self.discard()
        if isinstance(value, OSError):  # a full disk, a size limit: the previous set is intact
            name = Path(value.filename).name if value.filename else "a result file"
            raise VbikitError(f"{self.folder}: writing {name} failed ({value.strerror or value}); the previous "
                              "results there are untouched") from None


def _set_name(name) -> bool:
    """Whether ``name`` is a plain file name a result set may hold (not the manifest, the lock or staging)."""
    return (isinstance(name, str) and name not in ("", ".", "..", MANIFEST_NAME, LOCK_NAME) and "/" not in name
            and "\\" not in name and "\0" not in name and Path(name).name == name and not name.startswith(".staging-"))


def previous_set(folder) -> list[str]:
    """The names of the files the result set in ``folder`` lists in its ``manifest.json``.

    Parameters
    ----------
    folder : str or os.PathLike
        An output folder.

    Returns
    -------
    list of str
        Plain file names (entries that are not plain names are ignored); empty
        when the folder has no readable manifest.
    """
    try:  # never through a link, never blocking on a pipe planted under the manifest's name
        fd = os.open(Path(folder) / MANIFEST_NAME, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
        with os.fdopen(fd, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                return []
            data = json.loads(f.read(MAX_TEXT_INPUT).decode("utf-8"))
        names = [e.get("name") for e in data["files"] if isinstance(e, dict)]
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
        return []
    return [n for n in dict.fromkeys(n for n in names if isinstance(n, str)) if _set_name(n)]


def _remove_file(path: Path) -> None:
    """Remove a file (a link itself, never what it points to); folders and missing files are left alone."""
    try:
        st = os.lstat(path)
    except OSError:
        return
    if stat.S_ISREG(st.st_mode) or stat.S_ISLNK(st.st_mode):
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)


# ---------------------------------------------------------------- locks

def _holder_text(raw: bytes) -> str:
    try:
        h = json.loads(raw.decode("utf-8"))
        return (f"pid {h['pid']} on {h['host']} (user {h['user']}), running `{h['command']}` "
                f"since {h['started']}")
    except (ValueError, KeyError, TypeError, UnicodeDecodeError):
        return "another vbikit process"


class FolderLock:
    """An exclusive lock held on an output folder (see :func:`lock_folder`).

    Parameters
    ----------
    folder : pathlib.Path
        The locked folder.
    fd : int
        The open, ``flock``-ed lock file.
    created : bool
        Whether the folder was created for this lock (it is removed again
        on release if it is still empty).
    """

    def __init__(self, folder: Path, fd: int, created: bool):
        self.folder, self.fd, self.created = folder, fd, created

    def release(self) -> None:
        """Remove the lock file and release the lock (idempotent).

        Returns
        -------
        None
        """
        if self.fd is None:
            return
        with contextlib.suppress(OSError):  # only our own lock file (not one put in its place since)
            path, st = self.folder / LOCK_NAME, os.fstat(self.fd)
            if (os.lstat(path).st_ino, os.lstat(path).st_dev) == (st.st_ino, st.st_dev):
                os.unlink(path)
        os.close(self.fd)
        self.fd = None
        if self.created:
            with contextlib.suppress(OSError):
                self.folder.rmdir()  # only if the run left nothing in it

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def lock_folder(folder, command: str = "vbikit", flag: str = "--out") -> FolderLock:
    """Lock an output folder for one writer, creating it if needed.

    Parameters
    ----------
    folder : str or os.PathLike
        The output folder.
    command : str
        What the holder runs (shown to a refused second writer).
    flag : str
        The option that named the folder (for messages).

    Returns
    -------
    FolderLock
        Release it (or use it as a context manager) when the run is done; the
        kernel releases it if the process dies.

    Raises
    ------
    LockError
        The folder is locked by another process (the message names it).
    VbikitError
        The folder cannot be created or written.
    """
    import fcntl

    folder = Path(folder)
    created = not folder.exists()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise VbikitError(f"{flag} {folder}: is a file; give a folder for the results") from None
    except OSError as e:
        raise VbikitError(f"{flag} {folder}: cannot create the folder ({e.strerror or e})") from None
    path = folder / LOCK_NAME
    for _ in range(100):
        fd = _open_lock_file(path, folder, flag)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                os.close(fd)
                raise VbikitError(f"{flag} {folder}: cannot lock it ({e.strerror or e})") from None
            holder = _holder_text(os.pread(fd, 4096, 0))
            os.close(fd)
            raise LockError(f"{flag} {folder}: in use by {holder}; wait for it to finish or give another "
                            "folder") from None
        try:  # the holder may have removed the file between our open and our lock: lock the current one
            st = os.lstat(path)
            same = (st.st_dev, st.st_ino) == (os.fstat(fd).st_dev, os.fstat(fd).st_ino)
        except FileNotFoundError:
            same = False
        if not same:
            os.close(fd)
            continue
        info = {"pid": os.getpid(), "host": socket.gethostname(), "user": _user(), "command": command,
                "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(info).encode(), 0)
        return FolderLock(folder, fd, created)
    raise LockError(f"{flag} {folder}: the lock file keeps changing; another process is using the folder")


def _open_lock_file(path: Path, folder: Path, flag: str) -> int:
    """Open (creating it exclusively if absent) the lock file, never through a link, checked before any write.

    The lock is created with ``O_CREAT | O_EXCL | O_NOFOLLOW``; an existing one
    (a holder's, or one left by a killed run) is opened with ``O_NOFOLLOW``
    and must be a regular file of this user with one link: a symbolic link,
    a hard link to another file, a pipe, a device or another user's file
    planted under that name in a shared folder is refused, never written to
    (another user's lock that is held is reported as in use, naming its holder).
    """
    flags = os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    fd = None
    for _ in range(100):
        try:
            fd = os.open(path, flags | os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o666)
            break
        except FileExistsError:
            pass
        except OSError as e:
            raise VbikitError(f"{flag} {folder}: cannot write there ({e.strerror or e})") from None
        try:
            try:
                fd = os.open(path, flags | os.O_RDWR)
            except PermissionError:  # another user's file: read-only, to report a holder, never to write
                fd = os.open(path, flags | os.O_RDONLY)
            break
        except FileNotFoundError:  # its holder removed it between the two opens: create it
            continue
        except OSError as e:
            if e.errno == errno.ELOOP:
                raise LockError(_planted_lock(path, folder, flag, "a symbolic link")) from None
            try:
                kind = _file_kind(os.lstat(path).st_mode)
            except OSError:
                kind = None
            if kind is not None:
                raise LockError(_planted_lock(path, folder, flag, kind)) from None
            raise VbikitError(f"{flag} {folder}: cannot write there ({e.strerror or e})") from None
    if fd is None:
        raise LockError(f"{flag} {folder}: the lock file keeps changing; another process is using the folder")
    _check_lock_fd(fd, path, folder, flag)
    return fd


def _check_lock_fd(fd: int, path: Path, folder: Path, flag: str) -> None:
    """Refuse (closing ``fd``) an opened lock that is not a regular file of this user with one link."""
    import fcntl

    st = os.fstat(fd)
    problem = None
    if not stat.S_ISREG(st.st_mode):
        problem = _file_kind(st.st_mode)
    elif st.st_uid != os.geteuid():
        try:  # a lock held by another user's run is "in use" (flock writes nothing)
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                holder = _holder_text(os.pread(fd, 4096, 0))
                os.close(fd)
                raise LockError(f"{flag} {folder}: in use by {holder}; wait for it to finish or give another "
                                "folder") from None
        problem = f"a file of {_owner(st.st_uid)}"
    elif st.st_nlink != 1:
        problem = f"a file with {st.st_nlink} hard links (another name of some other file)"
    if problem is not None:
        os.close(fd)
        raise LockError(_planted_lock(path, folder, flag, problem))


def _planted_lock(path: Path, folder: Path, flag: str, what: str) -> str:
    return (f"{flag} {folder}: {path.name} there is {what}, not a lock file of this user; it is not written to "
            "(someone else may have planted it); remove it if it is safe to, or give another folder")


def _file_kind(mode: int) -> str | None:
    for test, name in ((stat.S_ISLNK, "a symbolic link"), (stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a pipe"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a device"), (stat.S_ISBLK, "a device")):
        if test(mode):
            return name
    return None if stat.S_ISREG(mode) else "not a regular file"


def _owner(uid: int) -> str:
    try:
        import pwd

        return f"user {pwd.getpwuid(uid).pw_name} (uid {uid})"
    except (ImportError, KeyError):
        return f"uid {uid}"


def _user() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # pragma: no cover - no passwd entry
        return str(os.getuid())


# ---------------------------------------------------------------- inputs

def check_input_file(path, what: str = "file", pipe_ok: bool = True) -> Path:
    """Check that ``path`` names a readable file (or, with ``pipe_ok``, a pipe) before any work.

    Parameters
    ----------
    path : str or os.PathLike
        The file the user named.
    what : str
        How messages name it (``"--config"``, ``"road file"``).
    pipe_ok : bool
        Accept a pipe (``<(...)``); inputs read more than once pass False.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    InputFileError
        Missing, a folder, a device, a socket, or (without ``pipe_ok``) a pipe.
    """
    if str(path) == "":
        raise InputFileError(f"{what} '': give a file name")
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputFileError(f"{what} {str(p)!r} does not exist") from None
    except OSError as e:
        raise InputFileError(f"{what} {str(p)!r}: {e.strerror or e}") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputFileError(f"{what} {str(p)!r} is a folder; give a file")
    if stat.S_ISFIFO(st.st_mode):
        if not pipe_ok:
            raise InputFileError(f"{what} {str(p)!r} is a pipe; it is read more than once (workers, resume), so "
                                 "save it to a file first")
    elif not stat.S_ISREG(st.st_mode):
        raise InputFileError(f"{what} {str(p)!r} is a device or socket, not a file")
    return p


def read_text_input(path, what: str = "file") -> str:
    """Read a text input file (config, study file) after :func:`check_input_file`.

    Parameters
    ----------
    path : str or os.PathLike
        The file; a pipe is read once.
    what : str
        How messages name it.

    Returns
    -------
    str
        The text, UTF-8, a leading byte-order mark removed.

    Raises
    ------
    InputFileError
        Missing, a folder, a device, larger than :data:`MAX_TEXT_INPUT`, unreadable or not UTF-8.
    """
    p = check_input_file(path, what)
    try:
        with open(p, "rb") as f:
            raw = f.read(MAX_TEXT_INPUT + 1)
    except OSError as e:
        raise InputFileError(f"{what} {str(p)!r}: {e.strerror or e}") from None
    if len(raw) > MAX_TEXT_INPUT:
        raise InputFileError(f"{what} {str(p)!r} is larger than {format_bytes(MAX_TEXT_INPUT)}; not a scenario file")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise InputFileError(f"{what} {str(p)!r} is not UTF-8 text (byte {e.start}: {raw[e.start:e.start + 1]!r}); "
                             "save it as UTF-8") from None


# ---------------------------------------------------------------- memory

def available_memory() -> int | None:
    """Bytes of memory this process can still allocate: MemAvailable, capped by a cgroup limit.

    Returns
    -------
    int or None
        None where neither ``/proc/meminfo`` nor ``sysconf`` tells.
    """
    avail = None
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError):
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, AttributeError):  # pragma: no cover
            return None
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
        if limit != "max":
            avail = min(avail, max(int(limit) - used, 0))
    except (OSError, ValueError):
        pass
    return avail


def format_bytes(n: float) -> str:
    """``n`` bytes as text with a binary unit (``"24.0 GiB"``).

    Parameters
    ----------
    n : float
        A byte count (may be inf).

    Returns
    -------
    str
    """
    if not math.isfinite(n):
        return "an unbounded amount"
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n / 1024:.3g} EiB"


# ---------------------------------------------------------------- runtime folders

def _writable_dir(path: Path, private: bool = False) -> bool:
    """Whether ``path`` is (or can be made) a folder this process can write; ``private``: ours, 0700."""
    try:
        path.mkdir(parents=True, exist_ok=True, mode=0o700 if private else 0o777)
        if private:
            st = os.lstat(path)
            if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid():
                return False
        tempfile.TemporaryFile(dir=path).close()
        return True
    except OSError:
        return False


def configure_runtime_dirs(environ=None, package_dir=None) -> dict:
    """Point numba's cache and matplotlib's config at writable places if their defaults are not.

    numba caches compiled kernels beside the sources (``__pycache__``); on a
    read-only install it falls back to ``~/.cache`` and, with an unwritable
    HOME, fails ("no locator available"). Unless the user set them, this
    sets ``NUMBA_CACHE_DIR`` (when ``__pycache__`` is not writable) to the
    first writable of ``$XDG_CACHE_HOME/vbikit/numba``, ``~/.cache/vbikit/numba``
    and a private ``<tmp>/vbikit-<uid>/numba``, and ``MPLCONFIGDIR`` (when
    matplotlib's config folder is not writable) likewise. Called when
    :mod:`vbikit` is imported, before numba or matplotlib are.

    Parameters
    ----------
    environ : mutable mapping, optional
        The environment to update (default ``os.environ``).
    package_dir : path, optional
        vbikit's package folder (default: this file's folder).

    Returns
    -------
    dict
        The variables set (empty if the defaults work).
    """
    env = os.environ if environ is None else environ
    pkg = Path(package_dir) if package_dir is not None else Path(__file__).resolve().parent
    home = Path(env.get("HOME") or "~").expanduser()
    tmp = Path(tempfile.gettempdir()) / f"vbikit-{os.getuid()}"
    done = {}

    def first_writable(sub: str, user_base: Path) -> str | None:
        for cand, private in ((user_base / "vbikit" / sub, False), (tmp / sub, True)):
            if _writable_dir(cand.parent, private) and _writable_dir(cand, private):
                return str(cand)
        return None

    cache_base = Path(env["XDG_CACHE_HOME"]) if env.get("XDG_CACHE_HOME") else home / ".cache"
    if not env.get("NUMBA_CACHE_DIR") and not _writable_dir(pkg / "__pycache__"):
        d = first_writable("numba", cache_base)
        if d:
            env["NUMBA_CACHE_DIR"] = done["NUMBA_CACHE_DIR"] = d
            numba_config = sys.modules.get("numba.core.config")
            if numba_config is not None and environ is None:  # numba already imported: tell it too
                numba_config.CACHE_DIR = d
    config_base = Path(env["XDG_CONFIG_HOME"]) if env.get("XDG_CONFIG_HOME") else home / ".config"
    if not env.get("MPLCONFIGDIR") and not _writable_dir(config_base / "matplotlib"):
        d = first_writable("matplotlib", cache_base)
        if d:
            env["MPLCONFIGDIR"] = done["MPLCONFIGDIR"] = d
    return done
