"""Output paths, checked before any work: never destroy data, never write where it was not asked.

Rules (the same for every command):

* A results file (``run --out FILE.csv``, ``export --format ssp --out FILE.ssp``)
  replaces only a regular file.  Its JSON sidecar must be another file than the
  results themselves.
* An output folder (``sweep``, ``report``, ``plot``, ``build``, ``export --format
  osp``) must be a folder if it exists.
* The folder that holds a results file, or an output folder itself, is created
  with its missing parents, as ``mkdir -p`` does (``sweep --out sweeps/kp`` on a
  fresh clone).  The folders that exist are taken as the user gave them; each
  folder rover-cosim creates is made and then opened without following links
  (:func:`make_folders`), so a link planted there, or one already dangling
  there, is refused in one line and nothing is written through it.
* Whatever cannot be written is found out here, by writing and deleting a probe
  file, not after the run.

Every refusal is one :class:`OutputPathError` line naming the option and the path.

Files (every file rover-cosim writes, in any folder, goes through :class:`NewFile`;
assume that another user can write into an output folder):

* A file is written under a new, unpredictable name beside its final one
  (``.NAME.<pid>.<random>.part``), created exclusively and never through a link
  (``O_CREAT | O_EXCL | O_NOFOLLOW``), relative to its folder opened once, and is
  then renamed over the final name.  A rename replaces whatever has that name, a
  planted symbolic or hard link included, and never writes into the file a link
  points to.  Nothing is ever opened for writing by its final name.
* The folders between the output folder the user named (``root``) and the file
  (``figures/``, ``cache/``, ``path-I/``...) are opened one at a time without
  following links, and created if missing: a link or a file there is refused in
  one line, so a planted link cannot redirect the writing either.
* A write that fails (a full disk, no inodes, a quota, ``ulimit -f``, a read-only
  file system) is one :class:`OutputWriteError` line naming the file and the file
  system; the temporary file is removed and the final name keeps what it had.

A run's results (``run --out FILE.csv``) are two files written as one:
:class:`ResultFiles`.

The streams the command line prints on: :class:`ClosedPipeGuard` (a reader of
stdout that went away) and :func:`names_as_their_bytes` (a path the locale cannot
decode, printed as the bytes it is named by).
"""
import codecs
import contextlib
import errno
import json
import os
import secrets
import stat
import tempfile
from pathlib import Path

from .errors import OutputPathError, OutputWriteError  # noqa: F401  (part of this module's interface)

CREATES = "its folder is created if missing, with its parents (as mkdir -p does)"


def _kind(path):
    try:
        mode = path.stat().st_mode
    except OSError:
        return "something that cannot be read"
    for test, name in ((stat.S_ISREG, "file"), (stat.S_ISDIR, "folder"), (stat.S_ISCHR, "character device"),
                       (stat.S_ISBLK, "block device"),
                       (stat.S_ISFIFO, "named pipe"), (stat.S_ISSOCK, "socket")):
        if test(mode):
            return name
    return "special file"


def _reason(exc):
    return exc.strerror or str(exc)


def _probe(folder, option, path):
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".rover-cosim-probe-"):
            pass
    except OSError as exc:
        detail = _why(exc, folder)
        raise OutputPathError(f"{option} {path}: cannot write in {folder}: {_reason(exc)}"
                              + (f": {detail}" if detail else "")) from None


def _existing_ancestor(path):
    """The nearest of ``path`` and its parents that exists (a link counts, dangling or not), and the parts below it."""
    here, missing = Path(path), []
    while not os.path.lexists(here) and here != here.parent:
        missing.append(here.name)
        here = here.parent
    return here, missing[::-1]


def output_folder(path, option="--out", parents=True, shown=None, create=True):
    """Check (and create if missing, with its parents) an output folder; return it as a Path.

    ``parents``: kept for callers; missing parents are always created (as
    ``mkdir -p`` does), each through :func:`make_folders`.
    ``shown``: the path as the user gave it, for messages (default: ``path``).
    ``create``: False only checks that the folder could be made (its nearest
    existing parent is a writable folder), so that a command refused later
    leaves nothing behind; call again with True when the work starts.
    """
    path = Path(path)
    shown = path if shown is None else shown
    base, missing = _existing_ancestor(path)
    if not base.is_dir():
        kind = _kind(base) if base.exists() else "broken link"
        raise OutputPathError(f"{option} {shown}: {base} exists and is a {kind}, not a folder")
    if missing and not create:
        _probe(base, option, shown)
        return path
    if missing:
        try:
            os.close(make_folders(path))
        except OutputPathError as exc:
            raise OutputPathError(f"{option} {shown}: {exc}") from None
        except OutputWriteError as exc:
            raise OutputPathError(f"{option} {shown}: cannot create the folder {exc.folder}: "
                                  f"{exc.reason}") from None
    _probe(path, option, shown)
    return path


def results_file(path, option="--out", sidecar=True, create=True):
    """Check a results file path (and its sidecar's); create its folder (and its parents) if missing; return it.

    ``create``: as for :func:`output_folder` (False only checks).
    """
    from .results import sidecar_path

    path = Path(path)
    if path.name in ("", ".", ".."):
        raise OutputPathError(f"{option} {path}: names a folder; give a file name")
    targets = [path]
    if sidecar:
        side = sidecar_path(path)
        if side == path:
            raise OutputPathError(f"{option} {path}: its JSON sidecar would be {side}, the results file itself; "
                                  f"name the results FILE.csv")
        targets.append(side)
    for target in targets:
        if (target.exists() or target.is_symlink()) and not target.is_file():
            what = "its sidecar " if target is not path else ""
            raise OutputPathError(f"{option} {path}: {what}{target} exists and is a "
                                  f"{_kind(target) if target.exists() else 'broken link'}; rover-cosim replaces "
                                  f"only regular files")
    output_folder(path.parent, option=option, shown=path, create=create)
    return path


# -- writing files: never through a link, whole or not at all -----------------------

_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
_FOLDER_FLAGS = os.O_RDONLY | os.O_DIRECTORY | _CLOEXEC
_NEW_FILE_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | _CLOEXEC
#: Longest visible part of a final name in its temporary name (NAME_MAX is 255 bytes).
_MAX_SHOWN_NAME = 180


def _size(n):
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024


def _mount_point(folder):
    """The mount point of the file system that holds ``folder`` (the topmost folder with its device)."""
    here = Path(os.path.abspath(folder))
    while not here.exists() and here != here.parent:
        here = here.parent
    try:
        device = here.stat().st_dev
        while here != here.parent and here.parent.stat().st_dev == device:
            here = here.parent
    except OSError:
        pass
    return here


def _why(exc, folder):
    """Why a write into ``folder`` failed, naming the file system (None when errno says nothing more)."""
    mount = _mount_point(folder)
    code = exc.errno
    if code == errno.ENOSPC:
        try:
            fs = os.statvfs(folder)
            if fs.f_files and fs.f_favail == 0:
                return f"the file system at {mount} has no free inodes ({fs.f_files} in all)"
            return (f"the file system at {mount} is full ({_size(fs.f_bavail * fs.f_frsize)} free of "
                    f"{_size(fs.f_blocks * fs.f_frsize)})")
        except OSError:
            return f"the file system at {mount} is full"
    if code == getattr(errno, "EDQUOT", None):
        return f"your disk quota on the file system at {mount} is used up"
    if code == errno.EFBIG:
        import resource

        limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
        return (f"the file size limit of this process (ulimit -f) is {limit} bytes"
                if limit != resource.RLIM_INFINITY else f"the file system at {mount} takes no larger file")
    if code == errno.EROFS:
        return f"the file system at {mount} is read-only"
    if code in (errno.EACCES, errno.EPERM):
        here = Path(os.path.abspath(folder))
        while not here.exists() and here != here.parent:
            here = here.parent
        return f"no permission to write in {here}"
    return None


def write_error(exc, path, folder=False):
    """:class:`OutputWriteError` for ``exc`` (an OSError) met while writing ``path``: one line, naming the file system.

    ``folder``: ``path`` is a folder that could not be created or opened.
    """
    path = Path(path)
    reason = exc.strerror or str(exc) or type(exc).__name__
    detail = _why(exc, path if folder else path.parent)
    text = f": {detail}" if detail else ""
    if folder:
        return OutputWriteError(exc.errno, f"cannot create or open the folder {path}: {reason}{text}")
    return OutputWriteError(exc.errno, f"cannot write {path}: {reason}{text}; {path.name} is left as it was")


def _link_refusal(path, what="folder"):
    return OutputPathError(f"{path} is a link or not a {what}; rover-cosim does not write through links in its "
                           f"output folders (remove it, or give another output folder)")


def make_folders(path):
    """A file descriptor of the folder ``path`` (the caller closes it), made with its missing parents as ``mkdir -p``.

    The nearest existing parent is opened as given (the user's own path, links
    followed).  Below it, each missing folder is created and then opened relative
    to its parent's descriptor with O_NOFOLLOW, one at a time: a link found there
    (planted in between, or dangling before), or anything not a folder, is an
    :class:`OutputPathError` naming it, and nothing is created below it.  Any
    other failure is an :class:`OutputWriteError` naming the folder.
    """
    base, missing = _existing_ancestor(path)
    try:
        fd = os.open(base, _FOLDER_FLAGS)
    except OSError as exc:
        if exc.errno in (errno.ENOTDIR, errno.ELOOP, errno.ENOENT) and os.path.lexists(base):
            raise _link_refusal(base) from None
        raise _folder_error(exc, base) from None
    # on another failure, the folder asked for is named; the reason says where it failed
    return _open_down(fd, base, missing, lambda exc, here: _folder_error(exc, Path(path)))


def _open_down(fd, base, parts, error):
    """The descriptor of ``base/parts...``, from ``fd`` (``base``'s, consumed): each part opened relative to its
    parent with O_NOFOLLOW, and made first if it is missing.

    A link, or anything not a folder, is :func:`_link_refusal` of it; any other
    failure raises ``error(exc, folder)``, ``folder`` the part that failed.
    """
    here = base
    try:
        for part in parts:
            here = here / part
            for attempt in range(2):
                try:
                    child = os.open(part, _FOLDER_FLAGS | os.O_NOFOLLOW, dir_fd=fd)
                    break
                except FileNotFoundError:
                    if attempt:
                        raise
                    try:
                        os.mkdir(part, 0o777, dir_fd=fd)
                    except FileExistsError:
                        pass   # made meanwhile: a folder of its own is used, anything else refused by the open
            os.close(fd)
            fd = child
    except OSError as exc:
        os.close(fd)
        if exc.errno in (errno.ELOOP, errno.ENOTDIR):
            raise _link_refusal(here) from None
        raise error(exc, here) from None
    return fd


def _folder_error(exc, folder):
    """:func:`write_error` for a folder, keeping which folder failed and why (``folder``, ``reason``)."""
    error = write_error(exc, folder, folder=True)
    error.folder, error.reason = folder, _reason(exc)
    return error


def open_folder(folder, root=None):
    """A file descriptor of ``folder`` (the caller closes it); the parts below ``root`` opened without following links.

    ``root`` is the output folder the user named (default: ``folder`` itself).  It
    is opened as given, and created with its parents if missing
    (:func:`make_folders`); every folder
    between it and ``folder`` is opened with O_NOFOLLOW, one at a time, and
    created if missing.  A link, or anything that is not a folder, there is an
    :class:`OutputPathError`.
    """
    folder = Path(folder)
    root = folder if root is None else Path(root)
    try:
        parts = folder.relative_to(root).parts
    except ValueError:
        raise ValueError(f"{folder} is not inside {root}") from None
    try:
        fd = os.open(root, _FOLDER_FLAGS)
    except FileNotFoundError:
        fd = make_folders(root)
    except NotADirectoryError:
        raise OutputPathError(f"{root} exists and is a {_kind(root)}, not a folder") from None
    except OSError as exc:
        raise write_error(exc, root, folder=True) from None
    return _open_down(fd, root, parts, lambda exc, here: write_error(exc, here, folder=True))


class NewFile:
    """A new file that becomes ``path`` on :meth:`commit`, or disappears on :meth:`discard`.

    It is created beside ``path`` under an unpredictable name, exclusively and
    never through a link, in its folder opened by :func:`open_folder` (``root``:
    the output folder the user named; the folders below it are never followed
    through links).  ``file`` is the open file (text: UTF-8, no newline
    translation).  ``commit`` renames it over ``path``, replacing whatever is there
    (a link itself, never the file a link points to).
    """

    def __init__(self, path, mode="w", root=None, folder_fd=None):
        self.path = Path(path)
        # folder_fd: the folder already open (another file beside this one); this object closes its copy
        self.folder_fd = open_folder(self.path.parent, root) if folder_fd is None else os.dup(folder_fd)
        shown = self.path.name[:_MAX_SHOWN_NAME]
        try:
            while True:
                name = f".{shown}.{os.getpid()}.{secrets.token_hex(8)}.part"
                try:
                    fd = os.open(name, _NEW_FILE_FLAGS, 0o666, dir_fd=self.folder_fd)
                    break
                except FileExistsError:   # 2^64 names: only something planted
                    continue
        except OSError as exc:
            os.close(self.folder_fd)
            raise write_error(exc, self.path) from None
        self.name = name
        info = os.fstat(fd)
        self.identity = (info.st_dev, info.st_ino)
        self.file = os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8", "newline": ""}))
        self.done = False

    @property
    def temp(self):
        """The temporary file's path (absolute)."""
        return Path(os.path.abspath(self.path.parent)) / self.name

    def close(self):
        """Close the file (written out); a failed write is an OutputWriteError."""
        try:
            self.file.close()
        except OSError as exc:
            raise write_error(exc, self.path) from None

    def commit(self, name=None):
        """Close the file and rename it over ``path`` (or over ``name`` in the same folder); return the final path."""
        if self.done:
            raise ValueError(f"{self.path}: already committed or discarded")
        target = self.path if name is None else self.path.with_name(name)
        try:
            self.close()
            try:
                os.replace(self.name, target.name, src_dir_fd=self.folder_fd, dst_dir_fd=self.folder_fd)
            except IsADirectoryError:
                raise OutputPathError(f"{target} exists and is a folder; rover-cosim replaces only files") from None
            except OSError as exc:
                raise write_error(exc, target) from None
        except BaseException:
            self.discard()
            raise
        self.done = True
        os.close(self.folder_fd)
        return target

    def discard(self):
        """Close and remove the temporary file (the final name is untouched). Safe to call twice."""
        if self.done:
            return
        self.done = True
        try:
            self.file.close()
        except OSError:
            pass
        try:
            os.unlink(self.name, dir_fd=self.folder_fd)
        except OSError:
            pass
        os.close(self.folder_fd)

    def beside(self, path, mode="w"):
        """Another :class:`NewFile` in the same folder (opened once: it cannot have been swapped in between)."""
        path = Path(path)
        if path.parent != self.path.parent:
            raise ValueError(f"{path} is not beside {self.path}")
        return NewFile(path, mode, folder_fd=self.folder_fd)

    def reopen(self, mode="rb"):
        """The temporary file opened again (checked to be the same file, never through a link)."""
        return _open_same(self.name, self.identity, mode, self.path, dir_fd=self.folder_fd)

    def __enter__(self):
        return self.file

    def __exit__(self, kind, exc, tb):
        if kind is None:
            self.commit()
            return False
        failed = None
        if isinstance(exc, OSError) and not isinstance(exc, OutputWriteError) and exc.filename is None:
            # a write into this file failed (writes carry no file name; opening other files does); said
            # before the temporary file goes, so that the free space quoted is what the write met
            failed = write_error(exc, self.path)
        self.discard()
        if failed is not None:
            raise failed from None
        return False


def atomic_file(path, mode="w", root=None):
    """``with atomic_file(path, "w") as f: ...``: ``path`` appears whole, or keeps what it had (see :class:`NewFile`)."""
    return NewFile(path, mode, root)


def write_atomic(path, content, root=None):
    """Write ``content`` (str or bytes) to ``path`` through :class:`NewFile`; return ``path``."""
    with atomic_file(path, "wb" if isinstance(content, bytes) else "w", root) as f:
        f.write(content)
    return Path(path)


def _open_same(path, identity, mode, shown, dir_fd=None):
    """Open the existing file ``path`` (never through a link) and check that it is the file ``identity`` names."""
    flags = (os.O_RDONLY if mode == "rb" else os.O_RDWR) | os.O_NOFOLLOW | _CLOEXEC
    try:
        fd = os.open(path, flags, dir_fd=dir_fd)
    except OSError as exc:
        raise OutputPathError(f"{shown}: its temporary file {path} cannot be opened again ({exc.strerror or exc}); "
                              f"was it replaced?") from None
    info = os.fstat(fd)
    if (info.st_dev, info.st_ino) != tuple(identity) or not stat.S_ISREG(info.st_mode):
        os.close(fd)
        raise OutputPathError(f"{shown}: its temporary file {path} was replaced by another file while it was "
                              f"written; nothing was kept")
    return os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8", "newline": ""}))


class PartFile(os.PathLike):
    """The temporary file a run's rows stream into, as another process opens it: checked to be the one made for it.

    ``open(mode)`` opens it without following links and refuses a file that is
    not the one :class:`ResultFiles` created (its device and inode).  ``shown`` is
    the results file it will become, for messages.
    """

    def __init__(self, path, identity, shown):
        self.path, self.identity, self.shown = str(path), tuple(identity), str(shown)

    def __fspath__(self):
        return self.path

    def __repr__(self):
        return f"PartFile({self.path!r})"

    def exists(self):
        return os.path.lexists(self.path)

    def open(self, mode="w"):
        return _open_same(self.path, self.identity, mode, self.shown)


# -- a run's results: the CSV and its sidecar, replaced together ---------------------


def check_out_is_not_the_path(out, path, command="rover-cosim run"):
    """``--out`` must not overwrite the ``--path`` table (a CSV file) it is computed from.

    Raises
    ------
    OutputPathError
        When ``out`` is that file (the same name, or a link to it).
    """
    from .scenario import is_path_file

    if out is None or not is_path_file(path):
        return
    table, out_path = Path(path), Path(out)
    same = out_path.resolve() == table.resolve() or (out_path.exists() and table.exists()
                                                     and os.path.samefile(out_path, table))
    if same:
        raise OutputPathError(f"{command}: --out {out} is the path table given by --path {path}; the results "
                              f"would replace it: give another file")


def _sidecar_of(csv_path):
    return Path(csv_path).with_suffix(".json")


#: Statuses of a sidecar whose results an unfinished run may replace.
UNFINISHED = ("failed", "interrupted")


def holds_unfinished_result(csv_path):
    """Whether what is at ``csv_path`` may be replaced by an unfinished run: nothing, or a run recorded unfinished.

    True when nothing has that name, or when it is a regular file whose sidecar
    (a regular file, JSON) says ``"status"`` failed or interrupted.  Anything
    else (a complete result, a CSV without a readable sidecar, a link) is kept.
    """
    csv_path = Path(csv_path)
    side = _sidecar_of(csv_path)
    if not os.path.lexists(csv_path):
        return True
    try:
        if not (stat.S_ISREG(os.lstat(csv_path).st_mode) and stat.S_ISREG(os.lstat(side).st_mode)):
            return False
        with open(side, "rb") as f:
            meta = json.loads(f.read(16 << 20))
    except (OSError, ValueError, RecursionError):
        return False
    return isinstance(meta, dict) and meta.get("status") in UNFINISHED


def kept_name(csv_path, status):
    """Where an unfinished run's results go when ``csv_path`` holds a complete one: FILE.<status>.csv."""
    csv_path = Path(csv_path)
    return csv_path.with_name(f"{csv_path.stem}.{status}{csv_path.suffix}")


class ResultFiles:
    """A run's results file and its JSON sidecar, replaced together, only by a run that produced them.

    The rows are written into :attr:`part` (a :class:`NewFile` beside the CSV),
    by this process or another (:class:`PartFile`).  :meth:`finish` then decides:

    * nothing produced (not even the header: a run refused at initialization,
      stopped or failed before its first step, a write that failed): both files
      stay as they were, byte for byte, and the temporary file is removed;
    * a complete run: the CSV and the sidecar replace both files;
    * a run that did not complete (failed, interrupted, timed out) keeps its rows
      and a sidecar saying why.  They replace only nothing, or an earlier
      unfinished run (:func:`holds_unfinished_result`); over anything else (a
      complete result, a CSV whose sidecar is missing or damaged) they go beside
      it, to FILE.<status>.csv and FILE.<status>.json (:func:`kept_name`), and
      the earlier result stays.  Delete or move it to have an unfinished run take
      its name.

    "Together": both are written whole under temporary names first; then the CSV
    is renamed over its name, then the sidecar.  The sidecar names the CSV it
    describes (``results``: its bytes and SHA-256), so a process killed
    between the two renames leaves a pair whose mismatch a reader sees
    (:func:`rover_cosim.results.check_pair`; ``plot`` refuses it), never a pair
    that looks consistent and is not.  Use as a context manager: leaving the
    block without :meth:`finish` discards the temporary file.
    """

    def __init__(self, csv_path, root=None):
        self.path = Path(csv_path)
        self.sidecar = _sidecar_of(self.path)
        self.root = root
        self.rows = NewFile(self.path, "w", root)
        self.written = None

    @property
    def part(self):
        """The temporary CSV as another process opens it (:class:`PartFile`)."""
        return PartFile(self.rows.temp, self.rows.identity, self.path)

    def _digest(self):
        import hashlib

        digest = hashlib.sha256()
        size = 0
        with self.rows.reopen("rb") as f:
            while chunk := f.read(1 << 20):
                digest.update(chunk)
                size += len(chunk)
        return size, digest.hexdigest()

    def finish(self, metadata, status=None):
        """Put the results in place; return the CSV's final path, or None when the run produced nothing.

        ``metadata``: the sidecar (a dict), or None to write the CSV alone.
        ``status``: the run's ("complete", "failed", "interrupted"; default:
        ``metadata["status"]``).
        """
        try:
            self.rows.close()
            size, digest = self._digest()
            if size == 0:
                self.rows.discard()
                return None
            status = status or (metadata or {}).get("status", "complete")
            target = self.path
            if status != "complete" and not holds_unfinished_result(self.path):
                target = kept_name(self.path, status)
            if metadata is None:
                self.written = self.rows.commit(target.name)
                return self.written
            # the CSV's size and digest, not its name: identical runs give identical sidecars under any name
            meta = dict(metadata, results={"bytes": size, "sha256": digest})
            side = self.rows.beside(_sidecar_of(target))
            try:
                with side.file as f:
                    f.write(json.dumps(meta, indent=2, sort_keys=True, allow_nan=True) + "\n")
            except OSError as exc:
                side.discard()
                raise write_error(exc, side.path) from None
            except BaseException:
                side.discard()
                raise
            try:
                self.written = self.rows.commit(target.name)
            except BaseException:
                side.discard()
                raise
            side.commit()
            return self.written
        except BaseException:
            self.rows.discard()
            raise

    def discard(self):
        self.rows.discard()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.rows.discard()
        return False


def write_results(csv_path, write_rows, metadata, root=None):
    """Write a results CSV (``write_rows(file)``) and its sidecar as one (:class:`ResultFiles`); return the CSV's path."""
    with ResultFiles(csv_path, root) as out:
        try:
            write_rows(out.rows.file)
        except OSError as exc:
            if exc.filename is not None:
                raise
            raise write_error(exc, csv_path) from None
        return out.finish(metadata)


# -- stdout closed early -----------------------------------------------------------------


class _QuietWhenClosed:
    """A text stream that, at its first write or flush meeting a closed pipe (EPIPE), points its file
    descriptor at /dev/null and drops what was pending: it prints no more, as a Unix tool killed by
    SIGPIPE would not."""

    def __init__(self, stream):
        self._stream = stream
        self.closed_pipe = False

    def _closed(self):
        self.closed_pipe = True
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)
        except (OSError, ValueError, AttributeError):
            pass

    def write(self, text):
        if self.closed_pipe:
            return len(text)
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._closed()
            return len(text)

    def flush(self):
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._closed()
            try:   # what the pipe did not take now goes to /dev/null
                self._stream.flush()
            except OSError:
                pass
        except OSError:
            if not self.closed_pipe:
                raise

    def __getattr__(self, name):
        return getattr(self._stream, name)


class ClosedPipeGuard:
    """``with ClosedPipeGuard() as guard:`` sys.stdout and sys.stderr go quiet if their reader goes away.

    Inside, nothing raises BrokenPipeError and nothing prints "Broken pipe": the
    command goes on and finishes its files.  ``guard.stdout_closed`` says
    afterwards whether stdout's reader had gone.  The streams are flushed and put
    back on leaving.
    """

    def __enter__(self):
        import sys

        self._saved = {name: getattr(sys, name) for name in ("stdout", "stderr")}
        self._guards = {name: _QuietWhenClosed(stream) for name, stream in self._saved.items()}
        for name, guard in self._guards.items():
            setattr(sys, name, guard)
        return self

    @property
    def stdout_closed(self):
        return self._guards["stdout"].closed_pipe

    def __exit__(self, *exc):
        import sys

        try:
            for guard in self._guards.values():
                guard.flush()
        finally:
            for name, stream in self._saved.items():
                setattr(sys, name, stream)
        return False


# -- names on the terminal as they were typed ---------------------------------------------


def _as_their_bytes(error):
    """A codec error handler: a file name's undecodable byte (a surrogate U+DC80..U+DCFF, as Python decodes a
    name the locale cannot) is written as that byte; any other character the stream cannot encode as \\u escapes."""
    chars = error.object[error.start:error.end]
    if isinstance(error, UnicodeEncodeError) and all(0xDC80 <= ord(c) <= 0xDCFF for c in chars):
        return bytes(ord(c) - 0xDC00 for c in chars), error.end
    return codecs.backslashreplace_errors(error)


@contextlib.contextmanager
def names_as_their_bytes():
    """stdout and stderr write a path the locale could not decode (LC_ALL=C, a folder named 'bé') as the bytes
    it is named by, which the user's terminal shows as they typed it, instead of Python's '\\udcc3\\udca9'."""
    import sys

    codecs.register_error("rover_cosim.as_their_bytes", _as_their_bytes)
    streams = [(s, s.errors) for s in (sys.stdout, sys.stderr) if hasattr(s, "reconfigure")]
    for stream, _ in streams:
        try:
            stream.reconfigure(errors="rover_cosim.as_their_bytes")
        except (ValueError, OSError):   # closed, or not a text stream of ours to change
            pass
    try:
        yield
    finally:
        for stream, errors in streams:
            try:
                stream.reconfigure(errors=errors)
            except (ValueError, OSError):
                pass
