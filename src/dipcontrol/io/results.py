"""Results folders: refuse to overwrite, and write through a staged temporary folder.

Every command that writes files (``run``, ``compare --plot``, ``tune``, ``analyze --out``) goes
through these three functions, so that they all refuse a non-empty folder the same way and a
failure half-way leaves nothing half-written.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from dipcontrol.errors import ConfigError

__all__ = ["check_out_dir", "default_out_dir", "staged_folder"]


def default_out_dir(name: str, root: str | Path = "runs") -> Path:
    """``root/<YYYYmmdd-HHMMSS>-<name>``, with ``name`` reduced to letters, digits, ``-`` and ``_``."""
    from datetime import datetime

    safe = "".join(c if c.isalnum() or c in "-_" else "-" for c in name) or "run"
    return Path(root) / f"{datetime.now():%Y%m%d-%H%M%S}-{safe}"


def check_out_dir(out_dir: str | Path, force: bool) -> Path:
    """Refuse an existing non-empty results folder unless ``force`` (one-line ConfigError)."""
    out_dir = Path(out_dir)
    if out_dir.exists() and (not out_dir.is_dir() or (any(out_dir.iterdir()) and not force)):
        raise ConfigError(f"output folder {out_dir} is not empty; choose another --out or add --force")
    return out_dir


@contextmanager
def staged_folder(out_dir: Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``out_dir``; on success move its files into ``out_dir``,
    on any error delete it, so that a failure leaves no half-written results."""
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".dipcontrol-", dir=out_dir.parent))
    try:
        yield tmp
        if out_dir.exists():
            for path in tmp.iterdir():
                os.replace(path, out_dir / path.name)
            tmp.rmdir()
        else:
            os.rename(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
