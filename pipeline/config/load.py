"""Reading an experiment file: the file's bytes, its TOML, then the schema's validation
(:func:`pipeline.config.schema.experiment_from_dict`). The only part of the config package that
touches the file system."""

from __future__ import annotations

import math
from pathlib import Path

from .schema import Experiment, experiment_from_dict
from .source import ConfigError, parse_toml, read_experiment_file

__all__ = ["load_experiment", "parse_toml"]


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment TOML file.

    Raises
    ------
    ConfigError — if the file is missing, is not valid TOML, or fails validation
    """
    p = Path(path)
    d = read_experiment_file(path)
    for section in ("scenarios", "validation"):
        for i, sc in enumerate(d.get(section) or []):
            if isinstance(sc, dict) and isinstance(sc.get("path"), dict) \
                    and "file" in sc["path"]:
                sc["path"] = _read_path_file(sc, p.parent, f"{path}: {section}[{i}].path")
    return experiment_from_dict(d, str(path))


# columns of a path file by trajectory kind, and the key its rows go to
_PATH_COLUMNS = {"waypoints": (("x", "y"), "points"), "recorded": (("t", "x", "y"), "samples")}


def _read_path_file(sc: dict, base: Path, key: str) -> dict:
    """The scenario's ``path`` table with the rows of its ``file`` (a CSV with a header row
    naming the columns, relative to the experiment file; lines starting with # are comments)
    as ``points`` or ``samples``, and the line number of each row for messages."""
    from .paths import FILE_LINES

    table = dict(sc["path"])
    name = table["file"]
    kind = sc.get("trajectory")
    if not isinstance(name, str) or kind not in _PATH_COLUMNS:
        raise ConfigError(f"{key}.file: a path file is for trajectory = \"waypoints\" (x, y) "
                          f"or \"recorded\" (t, x, y), got trajectory = {kind!r}, "
                          f"file = {name!r}")
    cols, data_key = _PATH_COLUMNS[kind]
    if data_key in table:
        raise ConfigError(f"{key}: give either file or {data_key}, not both")
    f = Path(name) if Path(name).is_absolute() else base / name
    try:
        text = f.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ConfigError(f"{key}.file: no such file {f}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{key}.file: cannot read {f}: {exc}") from None
    rows, lines, header = [], [], None
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        cells = [c.strip() for c in line.split(",")]
        if header is None:
            header = [c.lower() for c in cells]
            missing = [c for c in cols if c not in header]
            if missing:
                raise ConfigError(f"{f} line {n}: the header {line!r} lacks the column"
                                  f"{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                                  f"(a {kind} file has the columns {', '.join(cols)})")
            where = [header.index(c) for c in cols]
            continue
        if len(cells) != len(header):
            raise ConfigError(f"{f} line {n}: {len(cells)} values, the header has "
                              f"{len(header)} ({', '.join(header)})")
        row = []
        for c, j in zip(cols, where, strict=True):
            try:
                x = float(cells[j])
            except ValueError:
                raise ConfigError(f"{f} line {n}: {c} = {cells[j]!r} is not a number") from None
            if not math.isfinite(x):
                raise ConfigError(f"{f} line {n}: {c} = {cells[j]} is not finite")
            row.append(x)
        rows.append(row)
        lines.append(n)
    if header is None:
        raise ConfigError(f"{f}: the file is empty (a header row {','.join(cols)}, then rows)")
    table[data_key], table[FILE_LINES] = rows, lines
    return table
