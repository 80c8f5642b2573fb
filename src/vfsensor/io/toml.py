"""TOML files of tables of numbers, strings and number arrays (calibrations, simulated truth).

Python reads TOML (``tomllib``) but does not write it; these files hold only flat tables of
scalars, strings and (nested) lists of numbers, which this writes exactly (``repr`` of a
float reads back as the same float).
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from vfsensor.errors import InputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def _value(value: Any, where: str) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):  # TOML has nan and inf, but a calibration never holds them
            raise InputError(f"{where} is not finite ({value}): cannot be written")
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v, where) for v in value) + "]"
    if hasattr(value, "item"):  # a NumPy scalar
        return _value(value.item(), where)
    raise InputError(f"{where}: cannot write a {type(value).__name__} to TOML")


def dumps(tables: dict[str, dict[str, Any]], header: str = "") -> str:
    """TOML text of {table: {key: value}} (values: bool, int, float, str, lists of them);
    ``header``: comment lines put first."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    for name, table in tables.items():
        if lines:
            lines.append("")
        lines.append(f"[{name}]")
        lines += [f"{key} = {_value(value, f'{name}.{key}')}" for key, value in table.items()]
    return "\n".join(lines) + "\n"


def write_toml(path: str | Path, tables: dict[str, dict[str, Any]], header: str = "") -> Path:
    """Write ``tables`` (see ``dumps``) to ``path`` atomically (a temporary file renamed, named
    as every output's: a killed run's leftover is removed by the next run)."""
    from vfsensor.io.table import remove_stale, temporary_prefix

    path = Path(path)
    text = dumps(tables, header)
    remove_stale(path.resolve())  # (what a killed run left, named as the tables' writer names it)
    fd, name = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".", prefix=temporary_prefix(path),
                                suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(name, path)
    except BaseException:
        Path(name).unlink(missing_ok=True)
        raise
    return path


def read_toml(path: str | Path, what: str = "file") -> dict[str, Any]:
    """The tables of a TOML file; InputError naming the file (``what`` it is) when it cannot
    be read or is malformed."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"cannot read the {what} {path}: {exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not a valid TOML file: {exc}") from None
