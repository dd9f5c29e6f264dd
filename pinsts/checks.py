"""Checks shared by every reader of a pinsts file and by the command line: each failure is a
``PinstsError`` whose message is one line naming the file, the field and what is wrong with it."""

from __future__ import annotations

import json
import math
import os

import numpy as np

from .errors import PinstsError


def check_writable(path: str | os.PathLike, what: str = "") -> str:
    """Refuse an output path that cannot be written: empty, a folder, or in a missing or read-only
    folder. Returns the path. Called before any work starts."""
    path = os.fspath(path)
    if not path.strip():
        raise PinstsError(f"the output path{' ' + what if what else ''} is empty")
    folder = os.path.dirname(os.path.abspath(path)) or "."
    if os.path.isdir(path):
        raise PinstsError(f"cannot write {path}: it is a folder")
    if not os.path.isdir(folder):
        raise PinstsError(f"cannot write {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise PinstsError(f"cannot write {path}: folder {folder} is not writable")
    return path


def read_npz(path: str | os.PathLike, kind: str) -> tuple[dict, dict]:
    """The arrays and the JSON ``meta`` object of a pinsts ``.npz`` file (``kind``: what it should be,
    for the messages). Any reading problem (missing, truncated, not a zip, not numpy, pickled objects,
    a meta that is not one JSON object) is a one-line PinstsError."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise PinstsError(f"no such {kind}: {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except Exception as e:  # zipfile, zlib, numpy's format parser, OSError: all mean "not readable"
        raise PinstsError(f"{path} is not a readable {kind} ({type(e).__name__})") from None
    if "meta" not in data:
        raise PinstsError(f"{path} is not a pinsts {kind}: it has no meta field")
    meta = data.pop("meta")
    if meta.shape != () or meta.dtype.kind != "U":
        raise PinstsError(f"{path}: the meta field is not a JSON string")
    try:
        meta = json.loads(str(meta))
    except (json.JSONDecodeError, RecursionError):
        raise PinstsError(f"{path}: the meta field is not valid JSON") from None
    if not isinstance(meta, dict):
        raise PinstsError(f"{path}: the meta field is a JSON {type(meta).__name__}, not an object")
    return data, meta


def check_format(path, meta: dict, fmt: str, version: int, kind: str) -> None:
    """``meta['format']`` must be ``fmt`` and ``meta['version']`` an integer this pinsts reads."""
    if meta.get("format") != fmt:
        raise PinstsError(f"{path} is not a pinsts {kind} (format {meta.get('format')!r})")
    v = meta.get("version")
    if not is_int(v) or not 1 <= v <= version:
        raise PinstsError(f"{path} has {kind} format version {v!r}; this pinsts reads 1 to {version}")


def is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value) -> bool:
    """A finite JSON number (not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def check_fields(path, where: str, record, types: dict) -> None:
    """Every key of ``types`` is in the dict ``record`` with a value that passes ``types[key]`` (a
    predicate, or a tuple of Python types; ``None`` in the tuple allows null)."""
    if not isinstance(record, dict):
        raise PinstsError(f"{path}: {where} is a JSON {type(record).__name__}, not an object")
    for key, want in types.items():
        if key not in record:
            raise PinstsError(f"{path}: {where} has no field {key!r}")
        value = record[key]
        ok = want(value) if callable(want) and not isinstance(want, type) else isinstance(value, want)
        if not ok:
            raise PinstsError(f"{path}: {where} field {key!r} has the wrong type or value ({value!r:.60})")


def check_array(path, name: str, a: np.ndarray, shape: tuple) -> None:
    """A real, finite array of ``shape`` (an entry ``None`` matches any length)."""
    if a.dtype.kind not in "fiu":
        raise PinstsError(f"{path}: {name} holds {a.dtype} values, not numbers")
    if a.ndim != len(shape) or any(w is not None and w != n for n, w in zip(a.shape, shape)):
        want = "(" + ", ".join("any" if w is None else str(w) for w in shape) + ")"
        raise PinstsError(f"{path}: {name} has shape {a.shape}, expected {want}")
    if not np.all(np.isfinite(a)):
        raise PinstsError(f"{path}: {name} holds NaN or infinite values")


def first_difference(stored, wanted, prefix: str = ""):
    """The first setting (dotted path, stored value, wanted value) in which two JSON-like trees
    differ, or None if they are equal (tuples compare as lists)."""
    stored, wanted = json.loads(json.dumps(stored)), json.loads(json.dumps(wanted))
    if isinstance(stored, dict) and isinstance(wanted, dict):
        for key in sorted(set(stored) | set(wanted)):
            name = f"{prefix}.{key}" if prefix else key
            if key not in stored or key not in wanted:
                return name, stored.get(key, "(absent)"), wanted.get(key, "(absent)")
            diff = first_difference(stored[key], wanted[key], name)
            if diff is not None:
                return diff
        return None
    return None if stored == wanted else (prefix or "(the whole)", stored, wanted)
