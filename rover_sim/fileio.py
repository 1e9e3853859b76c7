"""Every file rover_sim reads or writes goes through here: bounded reads, atomic writes.

Reading (:func:`read_input`, :func:`read_text`): a path is read only if it is a regular file
(a FIFO would block forever, ``/dev/zero`` never ends, a directory is no file), at most
``max_bytes`` of it (the per-kind limits in :data:`MAX_BYTES`, all overridable at once with the
environment variable ``ROVER_SIM_MAX_INPUT_BYTES``), and text is decoded as UTF-8 with an error
naming the byte offset.  Any problem is an :class:`InputError`, one line
``"<file>: <field>: <problem>"``.

Writing (:func:`atomic_write`): the bytes go to a temporary file in the target's own directory,
named ``.<name>.rover-sim-tmp-<pid>`` so that it is recognisable, are flushed to the disk
(``fsync``) and the file is renamed onto the target (``rename(2)`` is atomic within a file
system: a reader sees the old file or the new one, never half of one; the directory is fsynced
after it, so the rename itself survives a crash).  On any exception (a full disk, Ctrl-C, or
SIGTERM, which the CLI turns into an exception) the temporary file is removed and the target is
untouched.  A ``kill -9`` cannot be caught: the temporary file it leaves is removed by the next
write to the same path, once its PID is no longer alive.  Inside :func:`all_or_nothing` the
renames wait until every file of the group is written, so a multi-file output (a sweep's CSV and
PNG) appears completely or not at all (SIGINT and SIGTERM are deferred across the renames).

:func:`check_output` is the check a command makes *before* it simulates: the path is not a
directory or a special file, and its directory is (or can be created) writable, so that a long
run is never thrown away at the end for want of a place to put it.
"""
from __future__ import annotations

import contextlib
import os
import stat
from typing import Callable, Iterator

TMP_MARK = ".rover-sim-tmp-"

MiB = 1 << 20
MAX_BYTES = {  # bytes; far above any real file of the kind, far below what hurts a machine
    "scenario": 4 * MiB,
    "soil": 1 * MiB,
    "urdf": 64 * MiB,
    "heightmap": 1024 * MiB,
    "trace": 8192 * MiB,
    "table": 256 * MiB,      # study / conditions CSV files
}
ENV_MAX = "ROVER_SIM_MAX_INPUT_BYTES"


class InputError(ValueError):
    """An input file that cannot be read: one line ``"<file>: <field>: <problem>"``."""

    def __init__(self, file: str, field_name: str, problem: str):
        problem = " ".join(str(problem).split())
        super().__init__(f"{file}: {field_name}: {problem}")
        self.file, self.field, self.problem = str(file), field_name, problem


class OutputError(ValueError):
    """An output that cannot be written: one line ``"<file>: <field>: <problem>"``."""

    def __init__(self, file: str, field_name: str, problem: str):
        problem = " ".join(str(problem).split())
        super().__init__(f"{file}: {field_name}: {problem}")
        self.file, self.field, self.problem = str(file), field_name, problem


def max_bytes(kind: str) -> int:
    """The read limit for a kind of input (:data:`MAX_BYTES`, or ``$ROVER_SIM_MAX_INPUT_BYTES``)."""
    env = os.environ.get(ENV_MAX, "").strip()
    if env:
        try:
            value = int(float(env))
        except ValueError:
            value = 0
        if value > 0:
            return value
    return MAX_BYTES[kind]


# ----------------------------------------------------------------------------------- reading
_KIND = ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
         (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _not_regular(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "is a directory, not a file"
    for test, what in _KIND:
        if test(mode):
            return f"is {what}, not a regular file"
    return "is not a regular file"


def read_input(path: str | os.PathLike, field_name: str, limit: int) -> bytes:
    """The bytes of ``path`` if it is a regular file of at most ``limit`` bytes."""
    path = os.fspath(path)
    try:
        # O_NONBLOCK: opening a FIFO must not wait for a writer (fstat then refuses it)
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise InputError(path, field_name, "not found") from None
    except PermissionError:
        raise InputError(path, field_name, "cannot read (permission denied)") from None
    except OSError as exc:
        raise InputError(path, field_name, f"cannot read ({exc.strerror or exc})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise InputError(path, field_name, _not_regular(st.st_mode))
        if st.st_size > limit:
            raise InputError(path, field_name, _too_large(st.st_size, limit))
        chunks, n = [], 0
        while True:  # bounded even when st_size lies (a file that grows, /proc)
            chunk = os.read(fd, min(1 << 20, limit + 1 - n))
            if not chunk:
                break
            chunks.append(chunk)
            n += len(chunk)
            if n > limit:
                raise InputError(path, field_name, _too_large(n, limit, "more than"))
        return b"".join(chunks)
    except OSError as exc:  # EISDIR on some systems, EIO ...
        raise InputError(path, field_name, f"cannot read ({exc.strerror or exc})") from None
    finally:
        os.close(fd)


def _too_large(size: int, limit: int, how: str = "") -> str:
    return (f"file too large ({how + ' ' if how else ''}{size} bytes; the limit is {limit} bytes, "
            f"raise it with {ENV_MAX})")


def read_text(path: str | os.PathLike, field_name: str, limit: int) -> str:
    """:func:`read_input` decoded as UTF-8 (a BOM is dropped)."""
    data = read_input(path, field_name, limit)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(os.fspath(path), field_name, f"not UTF-8 text (byte {exc.start}: "
                         f"{data[exc.start:exc.start + 1]!r})") from None


# ----------------------------------------------------------------------------------- writing
def temp_name(path: str | os.PathLike, pid: int | None = None) -> str:
    """The temporary file a write to ``path`` uses: ``<dir>/.<name>.rover-sim-tmp-<pid>``."""
    path = os.path.abspath(os.fspath(path))
    d, base = os.path.split(path)
    return os.path.join(d, f".{base}{TMP_MARK}{os.getpid() if pid is None else pid}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def clean_orphans(path: str | os.PathLike) -> list[str]:
    """Remove the temporary files earlier writes to ``path`` left (their process is dead)."""
    path = os.path.abspath(os.fspath(path))
    d, base = os.path.split(path)
    prefix = f".{base}{TMP_MARK}"
    removed = []
    try:
        names = os.listdir(d)
    except OSError:
        return removed
    for name in names:
        if not name.startswith(prefix):
            continue
        tail = name[len(prefix):]
        if not tail.isdigit() or int(tail) == os.getpid() or _alive(int(tail)):
            continue
        try:
            os.unlink(os.path.join(d, name))
            removed.append(name)
        except OSError:
            pass
    return removed


def _existing_ancestor(d: str) -> str:
    while not os.path.lexists(d):
        parent = os.path.dirname(d)
        if parent == d:
            break
        d = parent
    return d


def check_output(path: str | os.PathLike, field_name: str) -> None:
    """Refuse, before any work, an output that could not be written: a directory, a special
    file, a missing directory that cannot be created, a directory that is not writable."""
    path = os.path.abspath(os.fspath(path))
    if os.path.isdir(path):
        raise OutputError(path, field_name, "is a directory; give a file name")
    if os.path.lexists(path) and not os.path.isfile(path):
        raise OutputError(path, field_name, "exists and is not a regular file")
    d = os.path.dirname(path)
    anc = _existing_ancestor(d)
    if not os.path.isdir(anc):
        raise OutputError(path, field_name, f"{anc} is not a directory")
    if anc != d:  # the directories below anc will be made at the write
        if not os.access(anc, os.W_OK | os.X_OK):
            raise OutputError(path, field_name, f"cannot create the directory {d} "
                              f"({anc} is not writable)")
        return
    probe = temp_name(path)
    try:  # a real write: os.access says yes to root on a read-only file system
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        os.close(fd)
        os.unlink(probe)
    except FileExistsError:
        pass  # our own temp (a write in progress in this process): the directory is writable
    except OSError as exc:
        raise OutputError(path, field_name, f"directory {d} is not writable "
                          f"({exc.strerror or exc})") from None


def _fsync_file(p: str) -> None:
    fd = os.open(p, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(d: str) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems cannot fsync a directory
        pass
    finally:
        os.close(fd)


def _unlink(p: str) -> None:
    try:
        os.unlink(p)
    except FileNotFoundError:
        pass


_group: list[tuple[str, str]] | None = None  # (temp, target) waiting for all_or_nothing's rename


def atomic_write(path: str | os.PathLike, write_fn: Callable[[str], None], suffix: str = "") -> None:
    """Call ``write_fn(tmp)`` to write a temporary file beside ``path``, fsync it and rename it
    onto ``path`` (module docstring); ``suffix`` is accepted for older callers and unused."""
    del suffix
    path = os.path.abspath(os.fspath(path))
    d = os.path.dirname(path)
    check_output(path, "output")
    os.makedirs(d, exist_ok=True)
    clean_orphans(path)
    tmp = temp_name(path)
    _unlink(tmp)  # a leftover of this very PID (PID reuse) is no write in progress
    try:
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))  # umask applies
        write_fn(tmp)
        _fsync_file(tmp)
        if _group is not None:
            if any(t == path for _, t in _group):
                raise OutputError(path, "output", "written twice in one command")
            _group.append((tmp, path))
            return
        os.replace(tmp, path)
    except OSError as exc:  # a full disk, a quota, a directory gone: the target is untouched
        _unlink(tmp)
        raise OutputError(path, "output", f"cannot write ({exc.strerror or exc}); the "
                          "previous file, if any, is untouched") from None
    except BaseException:
        _unlink(tmp)
        raise
    _fsync_dir(d)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM deferred to the end of the block (main thread; a signal mask would
    not do: the kernel hands a process signal to any thread that does not block it)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    held = (signal.SIGINT, signal.SIGTERM)
    old = {s: signal.signal(s, lambda signum, frame: caught.append(signum)) for s in held}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)
        if caught:
            signal.raise_signal(caught[0])  # now handled as it would have been


@contextlib.contextmanager
def all_or_nothing() -> Iterator[None]:
    """Inside this block, :func:`atomic_write` writes the temporary files and the renames wait
    for the end of the block: all of them then, or none if the block raises."""
    global _group
    if _group is not None:  # nested: the outer block commits
        yield
        return
    _group = []
    try:
        yield
        with _signals_held():  # Ctrl-C or SIGTERM between two renames waits until both are done
            pending = _group
            while pending:
                tmp, path = pending[0]
                try:
                    os.replace(tmp, path)
                except OSError as exc:
                    raise OutputError(path, "output", f"cannot write ({exc.strerror or exc})") from None
                pending.pop(0)
                _fsync_dir(os.path.dirname(path))
    finally:
        for tmp, _ in _group:
            _unlink(tmp)
        _group = None
