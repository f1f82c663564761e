"""The one writer of attopt's output folders: atomic folders, JSON, CSV with named unit-carrying
columns, NPZ. Every command (``solve``, ``estimate``, ``simulate``, ``campaign``) and every
``save(dir)`` method writes through this module.

Output-folder rule (one rule for every command)
-----------------------------------------------
* ``--out DIR`` may be absent or an empty folder; a folder with files in it is refused unless
  ``force=True`` (``--force``), which replaces it *atomically*: the new results are written
  complete into a hidden sibling folder and swapped in by ``rename``, so a reader sees either
  the old folder or the new one, never a mixture. A path that is a file, a symbolic link or
  not creatable is refused, with or without ``--force``.
* :func:`prepare_output_dir` checks all of this *before any work starts* (commands call it
  right after validating their input) and creates nothing; :func:`atomic_output_dir` checks
  again when committing.
* A failure inside :func:`atomic_output_dir` leaves nothing: not the folder, not its temporary
  sibling, not the parent folders it created (e.g. ``results/``).
* The default output folder of a named problem or scenario is
  ``results/<sanitised name>`` (:func:`default_output_dir`), which never leaves ``results/``.

Column rule
-----------
A time history is written under names ``<quantity>[_<component>][_<unit>]``: components are
``x, y, z`` for 3-vectors in a frame (``omega_B_x_rad_s``), ``x, y, z, w`` for scalar-last
quaternions (``q_BN_w``) and ``1..n`` otherwise (``h_w_1_Nms``); the unit suffix follows the
problem-file keys (``N m`` -> ``Nm``, ``rad/s`` -> ``rad_s``, ``A m^2`` -> ``Am2``,
``kg m^2`` -> ``kg_m2``). NPZ arrays are named ``<quantity>_<unit>`` (whole arrays) and carry a
``units_json`` entry mapping each array name to its unit.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import shutil
import tempfile
import unicodedata
import uuid
from pathlib import Path

import numpy as np

from attopt.errors import SpecError

__all__ = ["OUTPUT_ROOT", "MAX_NAME_LENGTH", "sanitise_name", "default_output_dir",
           "prepare_output_dir", "atomic_output_dir", "atomic_file", "write_json", "write_histories", "write_arrays",
           "column_names", "unit_suffix", "jsonable", "isatty"]

OUTPUT_ROOT = Path("results")
"""Parent of the default output folders (relative to the working directory)."""

MAX_NAME_LENGTH = 64
"""Longest default output-folder name (characters); longer names are cut and given a hash."""

_NAME_MAX = 255   # bytes per path component (ext4, APFS, NTFS)
_PATH_MAX = 4000  # bytes for the whole path (Linux PATH_MAX is 4096)


# --------------------------------------------------------------------------- names and paths

def sanitise_name(name, *, max_length: int = MAX_NAME_LENGTH) -> str:
    """A safe single folder name for ``name`` (a problem's or scenario's ``name``).

    Keeps ASCII letters, digits, ``.``, ``_`` and ``-``; every other run of characters
    (separators ``/`` and ``\\``, NUL, spaces, non-ASCII) becomes ``_``; leading and trailing
    ``.``, ``_``, ``-`` are stripped (so no ``..``, no hidden folder). An empty result is
    ``"unnamed"``. A result longer than ``max_length`` is cut and suffixed with 8 hex digits of
    the SHA-256 of the full name, so distinct long names stay distinct.
    """
    text = unicodedata.normalize("NFKC", str(name))
    s = re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("._-")
    if not s:
        s = "unnamed"
    if len(s) > max_length:
        digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:8]
        s = s[:max_length - 9].rstrip("._-") + "_" + digest
    return s


def default_output_dir(name, root=OUTPUT_ROOT) -> Path:
    """``root / sanitise_name(name)``: the default output folder, always directly inside
    ``root`` (default ``results/``)."""
    return Path(root) / sanitise_name(name)


def _as_path(out, option) -> Path:
    if isinstance(out, Path):
        text = str(out)
    elif isinstance(out, str):
        text = out
    else:
        raise SpecError(f"expected a folder path, got {type(out).__name__}", field=option)
    if not text or not text.strip():
        raise SpecError("the output folder name is empty", field=option)
    if "\0" in text:
        raise SpecError("the output path contains a NUL character", field=option)
    raw = os.fsencode(text)
    if len(raw) > _PATH_MAX:
        raise SpecError(f"the output path is too long ({len(raw)} bytes; at most {_PATH_MAX})",
                        field=option)
    for part in Path(text).parts:
        if len(os.fsencode(part)) > _NAME_MAX:
            raise SpecError(f"a folder name in the output path is too long "
                            f"({len(os.fsencode(part))} bytes; at most {_NAME_MAX})",
                            field=option)
    return Path(text)


def _short(path) -> str:
    s = str(path)
    return s if len(s) <= 120 else s[:80] + "..." + s[-30:]


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not os.path.lexists(p):
        p = p.parent
    return p


def prepare_output_dir(out, *, force: bool = False, option: str = "--out") -> Path:
    """Check that results may be written to the folder ``out``; returns it as a ``Path``.

    Cheap and side-effect free (nothing is created): commands call it before any long work, so
    an unusable output fails at once. Refused (:class:`~attopt.errors.SpecError` whose field is
    ``option``): an empty path, a NUL character, over-long names, a path that exists and is a
    file or a symbolic link, a folder with files in it unless ``force``, and a location where
    the folder cannot be created (tested by creating and removing a probe folder in the
    nearest existing parent).
    """
    path = _as_path(out, option)
    if os.path.islink(path):
        raise SpecError(f"{_short(path)!r} is a symbolic link; name the folder itself",
                        field=option)
    if path.exists():
        if not path.is_dir():
            raise SpecError(f"{_short(path)!r} exists and is not a directory; choose another "
                            "name (--force replaces only an output folder)", field=option)
        try:
            taken = any(path.iterdir())
        except OSError as err:
            raise SpecError(f"cannot read the output directory {_short(path)!r}: "
                            f"{err.strerror}", field=option) from None
        if taken and not force:
            raise SpecError(f"output directory {_short(path)!r} exists and is not empty; "
                            "choose another or pass --force to replace it", field=option)
    parent = _nearest_existing(path.parent)
    if not parent.is_dir():
        raise SpecError(f"cannot create the output directory {_short(path)!r}: "
                        f"{_short(parent)!r} is not a directory", field=option)
    try:
        probe = tempfile.mkdtemp(prefix=".attopt-probe-", dir=parent)
        os.rmdir(probe)
    except OSError as err:
        raise SpecError(f"cannot create the output directory {_short(path)!r}: "
                        f"{err.strerror or err} (in {_short(parent)!r})", field=option) from None
    return path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _remove_empty(dirs):
    for d in reversed(dirs):        # deepest last-created first
        with contextlib.suppress(OSError):
            d.rmdir()


@contextlib.contextmanager
def atomic_output_dir(out, *, force: bool = False, option: str = "--out"):
    """Yield a temporary folder; on normal exit it becomes ``out``, on an exception nothing is
    left (see the module docstring for the rule on an existing ``out``).

    The folder is checked with :func:`prepare_output_dir` on entry and again on commit (another
    process may have filled it meanwhile). Parent folders are created on entry and removed
    again, if still empty, when the body fails.
    """
    out = prepare_output_dir(out, force=force, option=option)
    missing = []
    p = out.absolute().parent
    while not os.path.lexists(p):
        missing.append(p)
        p = p.parent
    created = []
    try:
        for d in reversed(missing):
            d.mkdir()
            created.append(d)
        tmp = Path(tempfile.mkdtemp(prefix=".attopt-tmp-", dir=out.absolute().parent))
    except OSError as err:
        _remove_empty(created)
        raise SpecError(f"cannot create the output directory {_short(out)!r}: "
                        f"{err.strerror or err}", field=option) from None
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~_umask())
        _commit(tmp, out, force, option)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_empty(created)
        raise


def _commit(tmp: Path, out: Path, force: bool, option: str):
    if os.path.islink(out) or (out.exists() and not out.is_dir()):
        prepare_output_dir(out, force=force, option=option)  # raises the right message
    if not out.exists():
        os.rename(tmp, out)
        return
    if not any(out.iterdir()):
        out.rmdir()
        os.rename(tmp, out)
        return
    if not force:
        raise SpecError(f"output directory {_short(out)!r} was filled by someone else while "
                        "this command ran; nothing written (pass --force to replace it)",
                        field=option)
    old = out.absolute().parent / f".attopt-old-{uuid.uuid4().hex[:12]}"
    os.rename(out, old)
    try:
        os.rename(tmp, out)
    except OSError:
        os.rename(old, out)
        raise
    shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def atomic_file(path):
    """Yield a temporary path beside ``path`` (same folder, hidden name ending ``.tmp``); on
    normal exit it replaces ``path`` (``os.replace``: atomic on POSIX and Windows), on an
    exception it is removed and ``path`` is untouched. For files updated inside a folder that
    lives on (a campaign's per-run results); whole output folders use
    :func:`atomic_output_dir`. The file gets the usual permissions (``0666`` less the
    umask)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())      # mkstemp's 0600 would hide results from others
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


# --------------------------------------------------------------------------- JSON

def jsonable(obj):
    """Convert numpy scalars/arrays, enums, paths and non-finite floats into JSON-safe values
    (NaN and +-Inf become ``null``)."""
    import enum
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, enum.Enum):
        return jsonable(obj.value)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path, data) -> Path:
    """Write ``data`` as indented UTF-8 JSON (numpy values converted, non-finite floats as
    ``null``, see :func:`jsonable`); returns the path."""
    path = Path(path)
    path.write_text(json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n",
                    encoding="utf-8")
    return path


# --------------------------------------------------------------------------- tables

_UNIT_SUFFIX = {"": "", "-": "", "1": "", "kg m^2": "kg_m2", "(dimensionless)": ""}


def unit_suffix(unit: str) -> str:
    """The column/key suffix of a unit string as the problem files write it: ``"N m"`` ->
    ``"Nm"``, ``"N m s"`` -> ``"Nms"``, ``"rad/s"`` -> ``"rad_s"``, ``"A m^2"`` -> ``"Am2"``,
    ``"kg m^2"`` -> ``"kg_m2"``, ``"-"`` or ``""`` (dimensionless) -> ``""``."""
    u = (unit or "").strip()
    if u in _UNIT_SUFFIX:
        return _UNIT_SUFFIX[u]
    u = u.strip("()").replace("^", "").replace(" ", "").replace("/", "_")
    return re.sub(r"[^A-Za-z0-9_]", "", u)


def _is_frame_vector(name: str) -> bool:
    return bool(re.search(r"_(B|N|I|O|BN|ON|W)$", name)) or "_B_" in name or "_N_" in name


def column_names(name: str, n: int | None, unit: str = "") -> list:
    """Column names of one quantity (see the module docstring): ``n`` components (``None`` for
    a 1-D array); e.g. ``column_names("omega_B", 3, "rad/s")`` ->
    ``['omega_B_x_rad_s', 'omega_B_y_rad_s', 'omega_B_z_rad_s']``."""
    suf = unit_suffix(unit)
    tail = f"_{suf}" if suf else ""
    if n is None:
        return [name + tail]
    if n == 4 and name.startswith("q_"):
        comps = ["x", "y", "z", "w"]
    elif n == 3 and _is_frame_vector(name):
        comps = ["x", "y", "z"]
    else:
        comps = [str(i + 1) for i in range(n)]
    return [f"{name}_{c}{tail}" for c in comps]


def _split_column(value):
    if isinstance(value, tuple) and len(value) == 2 and isinstance(value[1], str):
        return np.asarray(value[0]), value[1]
    return np.asarray(value), ""


def write_arrays(path, arrays: dict, *, compressed: bool = True) -> Path:
    """Write named arrays of any lengths as one NPZ file: each ``name -> array`` or
    ``name -> (array, unit)`` is stored under ``<name>_<unit suffix>`` (the name alone when
    dimensionless), plus ``units_json`` (a JSON string: stored name -> unit). Returns the path."""
    path = Path(path)
    out, units = {}, {}
    for k, v in arrays.items():
        a, u = _split_column(v)
        key = column_names(k, None, u)[0]
        out[key] = a
        units[key] = u
    (np.savez_compressed if compressed else np.savez)(path, **out,
                                                      units_json=np.array(json.dumps(units)))
    return path


def write_histories(path_stem, columns: dict, *, csv: bool = True, npz: bool = True) -> list:
    """Write equal-length time histories as ``<stem>.csv`` and ``<stem>.npz``.

    ``columns`` maps a quantity name to an array (m,) or (m, n), or to ``(array, unit)``; the
    CSV gets one named column per component (:func:`column_names`), the NPZ one array per
    quantity named ``<quantity>_<unit suffix>`` plus ``units_json``. Booleans are written as
    0/1. Returns the written paths.
    """
    stem = Path(path_stem)
    items = [(k, *_split_column(v)) for k, v in columns.items()]
    lengths = {k: a.shape[0] if a.ndim else 1 for k, a, _ in items}
    if len(set(lengths.values())) > 1:
        raise SpecError(f"time histories of unequal length: {lengths}", field=stem.name)
    written = []
    if npz:
        written.append(write_arrays(stem.with_suffix(".npz"),
                                    {k: (a, u) for k, a, u in items}, compressed=False))
    if csv:
        names, cols = [], []
        for k, a, u in items:
            a = np.asarray(a, dtype=float)
            if a.ndim == 1:
                names += column_names(k, None, u)
                cols.append(a)
            else:
                a = a.reshape(a.shape[0], -1)
                names += column_names(k, a.shape[1], u)
                cols += [a[:, i] for i in range(a.shape[1])]
        np.savetxt(stem.with_suffix(".csv"), np.column_stack(cols) if cols else np.zeros((0, 0)),
                   delimiter=",", header=",".join(names), comments="", fmt="%.12g")
        written.append(stem.with_suffix(".csv"))
    return written


def isatty(stream) -> bool:
    """Whether ``stream`` is a terminal (False for a closed or replaced stream)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False
