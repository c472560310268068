"""Output paths, checked before any work: never destroy data, never write where it was not asked.

Rules (the same for every command):

* A results file (``run --out FILE.csv``, ``export --format ssp --out FILE.ssp``)
  replaces only a regular file.  Its JSON sidecar must be another file than the
  results themselves.
* An output folder (``sweep``, ``report``, ``plot``, ``build``, ``export --format
  osp``) must be a folder if it exists.
* The folder that holds a results file, or an output folder itself, is created
  if it is missing, but not its parent folders: a typing error in a path is
  refused instead of becoming a tree of new folders.  (Built-in defaults such as
  ``build/fmus`` are created in full.)
* Whatever cannot be written is found out here, by writing and deleting a probe
  file, not after the run.

Every refusal is one :class:`OutputPathError` line naming the option and the path.
"""
import stat
import tempfile
from pathlib import Path

from .errors import OutputPathError  # noqa: F401  (part of this module's interface)

CREATES = "its folder is created if missing, but not that folder's parents"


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
        raise OutputPathError(f"{option} {path}: cannot write in {folder}: {_reason(exc)}") from None


def output_folder(path, option="--out", parents=False, shown=None, create=True):
    """Check (and create if missing) an output folder; return it as a Path.

    ``parents``: create missing parent folders too (for built-in defaults).
    ``shown``: the path as the user gave it, for messages (default: ``path``).
    ``create``: False only checks that the folder could be made (its parent is a
    writable folder), so that a command refused later leaves nothing behind;
    call again with True when the work starts.
    """
    path = Path(path)
    shown = path if shown is None else shown
    if path.exists() or path.is_symlink():
        if not path.is_dir():
            kind = _kind(path) if path.exists() else "broken link"
            raise OutputPathError(f"{option} {shown}: {path} exists and is a {kind}, not a folder")
    else:
        parent = path.parent
        if not parents and not parent.is_dir():
            what = "is not a folder" if parent.exists() else "does not exist"
            raise OutputPathError(f"{option} {shown}: {parent} {what} (rover-cosim creates the output folder "
                                  f"if it is missing, not its parents)")
        if not create:
            if parent.is_dir():
                _probe(parent, option, shown)
            return path
        try:
            path.mkdir(parents=parents, exist_ok=True)
        except OSError as exc:
            raise OutputPathError(f"{option} {shown}: cannot create the folder {path}: {_reason(exc)}") from None
    _probe(path, option, shown)
    return path


def results_file(path, option="--out", sidecar=True, create=True):
    """Check a results file path (and its sidecar's); create its folder if missing; return it as a Path.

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
