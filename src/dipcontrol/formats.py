"""Files in and out: JSON conversion (NumPy types to plain, NaN/inf to null) and the one
bounded TOML reader of parameter, scenario and controller files."""

from __future__ import annotations

import json
import math
import os
import re
import stat
from pathlib import Path
from typing import Any

import numpy as np

from dipcontrol.errors import ConfigError, DipcontrolError

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib


def jsonable(obj: Any) -> Any:
    """``obj`` with NumPy arrays/scalars as lists/numbers, complex as [re, im], NaN/inf as None."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, (complex, np.complexfloating)):
        return [jsonable(obj.real), jsonable(obj.imag)]
    return obj


def dumps(obj: Any, indent: int | None = 2) -> str:
    """Strict JSON text of ``obj`` (see :func:`jsonable`)."""
    return json.dumps(jsonable(obj), indent=indent, allow_nan=False)


MAX_TOML_BYTES = 10 << 20
"""Largest TOML file :func:`read_toml` reads, bytes: parameter, scenario and controller files
are a few kB, so anything near this is a mistake (a log, an image), not a configuration."""


def _file_kind(mode: int) -> str:
    for test, kind in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a pipe (FIFO)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return kind
    return "not a regular file"


def read_toml(path: str | Path, what: str, *, error: type[DipcontrolError] = ConfigError) -> dict[str, Any]:
    """Parse the TOML file ``path``; ``what`` names it in the messages ("scenario file").

    Every failure is one ``error`` (a one-line :class:`~dipcontrol.errors.DipcontrolError`):
    a missing or unreadable file, anything that is not a regular file (a directory, a FIFO,
    ``/dev/zero``, ``/dev/stdin``), a file over :data:`MAX_TOML_BYTES`, text that is not UTF-8
    and invalid TOML. The file is opened without blocking and checked with ``fstat`` before a
    byte is read, so a FIFO or a device gives the error at once instead of a read that never
    ends; at most ``MAX_TOML_BYTES + 1`` bytes are read, whatever the file claims its size is.
    """
    path = Path(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise error(
                f"{what} {path} is {_file_kind(info.st_mode)}, not a regular file; "
                f"give the path of a TOML file"
            )
        limit = f"{what} {path} is larger than {MAX_TOML_BYTES >> 20} MiB; give a TOML file"
        if info.st_size > MAX_TOML_BYTES:
            raise error(limit)
        with os.fdopen(fd, "rb") as file:
            fd = -1  # the file object closes it now
            data = file.read(MAX_TOML_BYTES + 1)
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    finally:
        if fd >= 0:
            os.close(fd)
    if len(data) > MAX_TOML_BYTES:
        raise error(limit)
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise error(f"{what} {path} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} {path} is not valid TOML: {exc}") from None


#: An array of scalars as tomli_w writes it: one item per line.
_TOML_ARRAY = re.compile(r"\[\n((?:[ ]+[^\[\]\n]+,\n)+)[ ]*\]")


def compact_toml_arrays(text: str, width: int = 100) -> str:
    """TOML text with each array of scalars on one line when that line fits in ``width``.

    tomli_w writes one item per line; a state or a diagonal of six numbers reads better as one
    line, and a matrix then as one row per line. Only the layout changes: the text parses to the
    same values.
    """

    def one_line(match: re.Match[str]) -> str:
        items = [line.strip().rstrip(",") for line in match.group(1).splitlines()]
        joined = "[" + ", ".join(items) + "]"
        return joined if len(joined) <= width else match.group(0)

    return _TOML_ARRAY.sub(one_line, text)
