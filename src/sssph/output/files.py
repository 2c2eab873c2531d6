"""Atomic files and the all-or-nothing output directory.

Every file is written atomically: to a temporary file beside the target, renamed onto
the target (:func:`os.replace`) only once it is complete, so a reader never sees a
half-written file and a failed write leaves an existing file untouched
(:func:`atomic_path`).

A set of files is written all or nothing: into a hidden staging folder inside the
output directory (:func:`open_staging`), and moved into place only when every file is
complete (:func:`commit_staged`). The hidden manifest ``.sssph-manifest.json``
(:data:`MANIFEST_FILENAME`, :func:`read_manifest`) lists the files of the set, so the
next commit removes the files of the previous set and never any other file.

Examples
--------
>>> import tempfile
>>> scratch = tempfile.TemporaryDirectory()
>>> out = Path(scratch.name)
>>> stage = open_staging(out, in_place=["marker.txt"])
>>> _ = (stage / "marker.txt").write_text("done")
>>> (stage / "sub").mkdir(); _ = (stage / "sub" / "a.txt").write_text("a")
>>> check_targets(out, ["sub/a.txt", "marker.txt"])
>>> [p.name for p in commit_staged(out, stage, ["sub/a.txt", "marker.txt"], last="marker.txt")]
['a.txt', 'marker.txt']
>>> read_manifest(out), sorted(p.name for p in out.iterdir())
(['sub/a.txt', 'marker.txt'], ['.sssph-manifest.json', 'marker.txt', 'sub'])
>>> scratch.cleanup()
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
from collections.abc import Iterator, Sequence
from pathlib import Path

from sssph.errors import SssphError

__all__ = [
    "OutputError",
    "atomic_path",
    "MANIFEST_FILENAME",
    "read_manifest",
    "open_staging",
    "remove_stale_staging",
    "check_targets",
    "commit_staged",
]

#: Hidden file listing the files of the complete result set in a directory.
MANIFEST_FILENAME = ".sssph-manifest.json"
_STAGING_PREFIX = ".sssph-staging-"


class OutputError(SssphError, ValueError):
    """An output request cannot be honoured (unknown format, unstorable attribute)."""


# --------------------------------------------------------------------------- atomic files
@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it onto `path` on success.

    The temporary file is created empty (permissions from the umask, as for a normal
    file) in the directory of `path`, so the final :func:`os.replace` is an atomic
    rename on POSIX and Windows. The caller writes the whole file to the yielded path.
    If the body raises, the temporary file is removed, any existing file at `path` is
    left untouched and the exception propagates.

    Parameters
    ----------
    path : path-like
        Final location of the file. Its directory must exist.

    Yields
    ------
    pathlib.Path
        Temporary path ``.{name}.{random}.tmp`` in the same directory.

    Examples
    --------
    >>> import tempfile
    >>> scratch = tempfile.TemporaryDirectory()
    >>> target = Path(scratch.name) / "note.txt"
    >>> with atomic_path(target) as tmp:
    ...     _ = tmp.write_text("done")
    >>> target.read_text(), [p.name for p in target.parent.iterdir()]
    ('done', ['note.txt'])
    >>> scratch.cleanup()
    """
    target = Path(path)
    tmp = _create_temporary(target)
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _create_temporary(target: Path) -> Path:
    """Create an empty, uniquely named file beside `target` and return its path."""
    for _ in range(100):
        tmp = target.with_name(f".{target.name}.{secrets.token_hex(6)}.tmp")
        try:
            fd = os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise OutputError(f"could not create a temporary file beside {target}")  # pragma: no cover


def _fsync(path: Path) -> None:
    """Flush `path` to disk so that the rename never exposes an empty file."""
    with open(path, "rb") as handle:
        os.fsync(handle.fileno())


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# --------------------------------------------------------------------------- manifest
def read_manifest(directory: str | os.PathLike[str]) -> list[str]:
    """Relative paths of the files sssph wrote in `directory` ([] if none): the complete
    result set, or, while a write is being committed, every file it may have left."""
    path = Path(directory) / MANIFEST_FILENAME
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return [str(f) for f in data.get("files", [])]
    except (OSError, ValueError, AttributeError):
        return []


def _write_manifest(out_dir: Path, files: Sequence[str], complete: bool) -> None:
    with atomic_path(out_dir / MANIFEST_FILENAME) as tmp:
        tmp.write_text(json.dumps({"complete": complete, "files": list(files)}, indent=1),
                       encoding="utf-8")


# --------------------------------------------------------------------------- staging
def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_staging(out_dir: Path, in_place: Sequence[str] = ()) -> None:
    """Remove staging folders left by runs that were killed while writing.

    Also removes the temporaries (``.{name}.*.tmp``, left by a killed
    :func:`atomic_path`) of the manifest and of the files named in `in_place`, the
    files written directly into `out_dir` rather than through a staging folder.
    """
    for entry in out_dir.glob(f"{_STAGING_PREFIX}*"):
        try:
            pid = int(entry.name[len(_STAGING_PREFIX):].split("-")[0])
        except ValueError:
            continue
        if entry.is_dir() and (pid == os.getpid() or not _pid_alive(pid)):
            shutil.rmtree(entry, ignore_errors=True)
    for name in (MANIFEST_FILENAME, *in_place):
        for tmp in out_dir.glob(f".{name}.*.tmp"):
            with contextlib.suppress(OSError):
                tmp.unlink()


def open_staging(out_dir: Path, in_place: Sequence[str] = ()) -> Path:
    """Create a new, empty staging folder in the existing directory `out_dir`.

    First removes what killed writes left (:func:`remove_stale_staging`, which is given
    `in_place`). The folder ``.sssph-staging-{pid}-{random}`` is named after this
    process, so a later write can tell whether its writer is still alive.

    Returns
    -------
    pathlib.Path
        The staging folder; write the files of the set into it, then
        :func:`commit_staged` it (or remove it with :func:`shutil.rmtree`).
    """
    remove_stale_staging(out_dir, in_place)
    stage = out_dir / f"{_STAGING_PREFIX}{os.getpid()}-{secrets.token_hex(4)}"
    stage.mkdir()
    return stage


def check_targets(out_dir: Path, rel: Sequence[str]) -> None:
    """Refuse, before anything is replaced, a commit that could not complete: a
    directory where a file goes, a file where a directory goes, or no write access."""
    for name in rel:
        target = out_dir / name
        if target.is_dir():
            raise OutputError(f"{target} is a directory; sssph writes a file there (move "
                              f"it away or choose another --out)")
        parent = target.parent
        while parent != out_dir and not parent.exists():
            parent = parent.parent
        if not parent.is_dir():
            raise OutputError(f"{parent} is a file; sssph needs a directory there (move "
                              f"it away or choose another --out)")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise OutputError(f"{parent} is not writable")


def commit_staged(out_dir: Path, stage: Path, rel: Sequence[str],
                  last: str | None = None) -> list[Path]:
    """Move the complete set of files staged in `stage` into `out_dir`.

    The previous marker (the file `last`) is removed first and the manifest records
    every file that may be present; then the new files are renamed in, the files of
    the previous set that the new one lacks (as the manifest lists them, never other
    files) removed, and the new manifest and the marker renamed in last. So at any
    moment — even if the process is killed — `out_dir` holds either the previous
    complete set or, for the instant of the swap, no marker, never a mixture under a
    marker. The staging folder is removed at the end.

    Parameters
    ----------
    out_dir : pathlib.Path
        The output directory.
    stage : pathlib.Path
        The staging folder (:func:`open_staging`) that holds the files.
    rel : sequence of str
        The staged files, as POSIX paths relative to `stage` (and to `out_dir`);
        check them first with :func:`check_targets`.
    last : str, optional
        The marker, one of `rel` (``results.nc``): moved in last, it is present only
        while the set is complete. If it is not in `rel`, no file is moved last, but a
        previous file of that name is still removed first.

    Returns
    -------
    list of pathlib.Path
        The files in `out_dir`, in the order of `rel`.

    Raises
    ------
    OutputError
        If a file cannot be moved (:class:`OSError`); the complete new set is then kept
        in `stage`, and the message says where.
    """
    # commit: remove the old marker, record every file that may be present, move the
    # new files in, drop the old set's leftovers, then the manifest and the marker
    # last. If this fails half-way, the complete new set stays in the staging folder
    # and the error says where.
    try:
        old = read_manifest(out_dir)
        if last is not None:
            marker = out_dir / last
            if marker.exists() and not marker.is_dir():
                marker.unlink()
        _write_manifest(out_dir, sorted(set(old) | set(rel)), complete=False)
        _fsync_dir(out_dir)
        final = last if last in rel else None
        for name in rel:
            if name != final:
                target = out_dir / name
                target.parent.mkdir(parents=True, exist_ok=True)
                os.replace(stage / name, target)
        for sub in {Path(name).parent for name in rel}:
            _fsync_dir(out_dir / sub)
        root = out_dir.resolve()
        for name in set(old) - set(rel):
            stale = out_dir / name
            if (stale.is_file() and not stale.is_symlink()
                    and stale.resolve().is_relative_to(root)):
                stale.unlink()
        _write_manifest(out_dir, rel, complete=True)
        if final is not None:
            os.replace(stage / final, out_dir / final)
        _fsync_dir(out_dir)
    except OSError as err:
        raise OutputError(f"could not move the results into {out_dir} ({err}); the "
                          f"complete new results are kept in {stage}") from None
    shutil.rmtree(stage, ignore_errors=True)
    return [out_dir / name for name in rel]
