"""Files that appear whole or not at all, for readers that watch a directory."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Callable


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
