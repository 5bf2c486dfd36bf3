"""Result files: written whole or not at all, checked writable before the work, and strict
JSON."""
from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Literal


def write_whole(path, write: Callable[[Path], None]) -> None:
    """`write` a hidden sibling of `path`, then rename it into place; nothing is left of a
    failed write. The hidden name keeps globs like window_*.png from matching it."""
    path = Path(path)
    partial = path.with_name(f".{path.name}")
    try:
        write(partial)
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)


def why_unwritable(path, kind: Literal["file", "directory"]) -> str | None:
    """Why `path` cannot be written as a `kind`, or None: commands ask before their long work,
    not after it. A directory is created, as the commands create theirs; a file's directory
    must exist, as nothing that writes a file (`write_whole` included) makes one. Tried with
    a probe file, since os.access passes root on a read-only mount."""
    path = Path(path)
    if kind == "directory":
        try:
            path.mkdir(parents=True, exist_ok=True)
        except FileExistsError:
            return "it is not a directory"
        except OSError as error:
            return f"cannot create it: {error.strerror}"
        return _cannot_write_in(path, "it")
    if path.is_dir():
        return "it is a directory"
    if not path.parent.exists():
        return f"directory {path.parent} does not exist"
    return _cannot_write_in(path.parent, str(path.parent))


def _cannot_write_in(directory: Path, called: str) -> str | None:
    """What the OS says to a probe file made and removed in `directory`, or None; the probe is
    hidden and uniquely named, so that neither globs nor a second command see it."""
    try:
        with tempfile.NamedTemporaryFile(dir=directory, prefix=".write_test_"):
            return None
    except OSError as error:
        return f"cannot write in {called}: {error.strerror}"


def to_json(value, indent: int | None = 2) -> str:
    """Strict JSON, which has no NaN or infinity: NaN is written as null, +-inf as the
    strings "inf" and "-inf" (lam = inf is a setting with a meaning)."""
    return json.dumps(_strict(value), indent=indent, allow_nan=False) + "\n"


def from_json(text: str):
    """What `to_json` wrote, with null back as NaN and "inf" / "-inf" as infinities (our
    formats have no other nulls and no such strings)."""
    return _numbers(json.loads(text))


_NON_FINITE = {"inf": math.inf, "-inf": -math.inf}


def _numbers(value):
    if value is None:
        return math.nan
    if isinstance(value, str):
        return _NON_FINITE.get(value, value)
    if isinstance(value, dict):
        return {key: _numbers(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_numbers(item) for item in value]
    return value


def _strict(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {key: _strict(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(item) for item in value]
    return value
