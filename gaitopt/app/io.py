"""Writing and reading result files.  The only module that writes results.

Every file is written to a temporary name in its target folder and renamed into place,
and every command writes its whole result folder as a temporary sibling that replaces
the old folder only at the end (:func:`result_folder`): a result folder is always one
complete run, or absent.  Its ``summary.json`` lists the files (``manifest``); readers
of result folders require it (:func:`require_complete`).  Files get the user's umask.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from gaitopt.core.errors import SpecError
from gaitopt.core.gait import Gait
from gaitopt.core.gait_file import gait_arrays, read_gait

__all__ = ["write_json", "write_text", "write_npz", "save_figure", "write_csv", "write_gait",
           "read_gait", "gait_arrays", "result_folder", "check_output_location",
           "require_complete"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()


def _atomic_write(path: Path, write) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.chmod(tmp, _FILE_MODE)                  # mkstemp makes 0600 files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def write_json(path: Path, data: Mapping[str, Any]) -> Path:
    """JSON (NaN and inf written as null), atomically."""
    text = json.dumps(_jsonable(data), indent=2, sort_keys=False) + "\n"
    return _atomic_write(path, lambda fh: fh.write(text.encode()))


def write_text(path: Path, text: str) -> Path:
    return _atomic_write(path, lambda fh: fh.write(text.encode()))


def write_npz(path: Path, **arrays: np.ndarray) -> Path:
    return _atomic_write(path, lambda fh: np.savez(fh, **arrays))


def save_figure(fig, path: Path, dpi: int = 110) -> Path:
    """Save a matplotlib Figure (PNG or GIF by suffix) atomically."""
    fmt = Path(path).suffix.lstrip(".") or "png"
    return _atomic_write(path, lambda fh: fig.savefig(fh, format=fmt, dpi=dpi))


def write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> Path:
    def fmt(v):
        if v is None:                        # a value that does not exist: an empty cell
            return ""
        if isinstance(v, float):
            return f"{v:.6g}"
        return str(v)
    text = ",".join(header) + "\n" + "".join(",".join(fmt(v) for v in r) + "\n" for r in rows)
    return write_text(path, text)


# -------------------------------------------------------------- gait files
def write_gait(path: Path, gait: Gait, params=None) -> Path:
    """``gait.npz``, with the model parameters it was made with (``params_json``)."""
    arrays = gait_arrays(gait)
    if params is not None:
        arrays["params_json"] = np.array(json.dumps(params.as_dict()))
    return write_npz(path, **arrays)


# -------------------------------------------------------------- result folders
def check_output_location(out: str | Path) -> Path:
    """A result folder path that can be written: not empty, not a file, not under a file,
    not a dangling link, its parent writable.  SpecError naming the path otherwise — before
    any work is done."""
    if str(out).strip() == "":
        raise SpecError("an empty output path; give a folder, e.g. --out results/run1",
                        source="--out")
    path = Path(out)
    if path.is_symlink() and not path.exists():
        raise SpecError("output path is a dangling link", source=str(out))
    if path.exists() and not path.is_dir():
        raise SpecError("output path exists and is not a folder", source=str(out))
    _check_writable_parent(path, out)
    _check_replaceable(path)
    return path


def check_output_file(out: str | Path) -> Path:
    """A file path that can be written (``--out FILE``): not empty, not a folder, not under a
    file, its folder writable.  SpecError naming it otherwise — before any work is done."""
    if str(out).strip() == "":
        raise SpecError("an empty output path; give a file, e.g. --out bench.json",
                        source="--out")
    path = Path(out)
    if path.is_dir():
        raise SpecError("output path is a folder; give a file name", source=str(out))
    _check_writable_parent(path, out)
    return path


def _check_writable_parent(path: Path, out) -> None:
    """The nearest existing folder above ``path`` is a folder (not a file) that can be
    written into (the folders below it are created then)."""
    parent = path.absolute().parent
    for anc in [parent, *parent.parents]:
        if anc.exists():
            if not anc.is_dir():
                raise SpecError(f"output path is under a file ({anc})", source=str(out))
            if not os.access(anc, os.W_OK | os.X_OK):
                raise SpecError(f"cannot write into {anc} (permission denied)",
                                source=str(out))
            _probe_writable(anc, out)
            return


def _probe_writable(folder: Path, out) -> None:
    """Create and remove an empty folder in ``folder``: what the permission bits do not
    tell (a read-only file system, an immutable folder, a root user) shows up here, before
    the work rather than after it."""
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".gaitopt-probe.", dir=folder))
    except OSError as exc:
        raise SpecError(f"cannot write into {folder} ({exc.strerror or exc})",
                        source=str(out)) from None


@contextlib.contextmanager
def result_folder(out: str | Path):
    """Write a result folder as a temporary sibling and move it into place at the end,
    replacing an old result only then; on any error or interrupt the temporary folder is
    removed and an old result stays as it was.  Yields the temporary folder's path.
    Adds a ``manifest`` (every file, its size) to the folder's summary.json."""
    out = check_output_location(out)
    _check_replaceable(out)
    parent = out.absolute().parent
    parent.mkdir(parents=True, exist_ok=True)
    _remove_dead_partials(parent, out.name)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.{os.getpid()}.", suffix=".partial",
                                dir=parent))
    os.chmod(tmp, 0o777 & ~_umask())
    try:
        yield tmp
        _add_manifest(tmp)
        old = None
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=parent))
            os.rmdir(old)
            os.replace(out, old)
        os.replace(tmp, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _remove_dead_partials(parent: Path, name: str) -> None:
    """Temporary folders of runs that were killed (their process is gone) are removed."""
    for tmp in parent.glob(f".{name}.*.partial"):
        try:
            pid = int(tmp.name[len(name) + 2:].split(".")[0])
            os.kill(pid, 0)                          # still running: leave it alone
        except ProcessLookupError:
            shutil.rmtree(tmp, ignore_errors=True)
        except (ValueError, PermissionError):
            pass


def _check_replaceable(out: Path) -> None:
    """An existing output folder is replaced only if it is empty or a gaitopt result that
    holds nothing but the files of its manifest: never anybody's other files."""
    if not out.is_dir():
        return
    files = {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()}
    if not files:
        return
    try:
        manifest = json.loads((out / "summary.json").read_text()).get("manifest")
    except (OSError, ValueError, UnicodeDecodeError):
        manifest = None
    foreign = sorted(files - set(manifest or {}) - {"summary.json"}) if manifest is not None \
        else sorted(files)
    if foreign:
        raise SpecError(f"the folder exists and holds files that are not this kind of result "
                        f"(e.g. {foreign[0]}); choose another --out or remove it",
                        source=str(out))


def _add_manifest(folder: Path) -> None:
    summary = folder / "summary.json"
    if not summary.is_file():
        return
    data = json.loads(summary.read_text())
    data["manifest"] = {str(p.relative_to(folder)): p.stat().st_size
                        for p in sorted(folder.rglob("*")) if p.is_file() and
                        p.name != "summary.json" and not p.name.startswith(".")}
    write_json(summary, data)


def require_complete(folder: Path, needs: str) -> None:
    """SpecError unless ``folder`` is a complete result (summary.json with a manifest that
    lists ``needs``, present with its recorded size)."""
    folder = Path(folder)
    what = "not a complete result folder"
    if not (folder / "summary.json").is_file():
        raise SpecError(f"{what}: no summary.json (an interrupted or foreign folder); give "
                        f"the gait file itself or rerun the command", source=str(folder))
    f = folder / needs
    for root in [folder, *folder.absolute().parents]:       # its own or an enclosing result
        summary = root / "summary.json"
        if not summary.is_file():
            continue
        try:
            manifest = json.loads(summary.read_text()).get("manifest")
        except (ValueError, UnicodeDecodeError):
            raise SpecError(f"{what}: {summary} is not valid JSON", source=str(folder)) from None
        if manifest is None:
            continue
        rel = str(f.absolute().relative_to(root.absolute()))
        if rel in manifest and f.is_file() and f.stat().st_size == manifest[rel]:
            return
        break
    raise SpecError(f"{what}: {needs} is missing or not listed in a manifest (an interrupted "
                    "run, or written by another tool)", source=str(folder))
