"""Parquet I/O: atomic writes with provenance in the schema-level metadata.

Every table carries, under the key ``twmr`` of its Arrow schema metadata, a JSON object with the
run's config, the project version, the git commit (when known) and the package versions, and
each column of the registry of :mod:`pipeline.tables` its unit and description. A file
is written to a temporary name in the same folder, flushed, fsynced and renamed over the target,
so a reader never sees a truncated table.
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import shutil
import subprocess
import tempfile
from functools import lru_cache
from importlib import metadata
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from .tables import column_metadata

META_KEY = b"twmr"
_PACKAGES = ("numpy", "numba", "deap", "pandas", "pyarrow", "joblib", "dask", "distributed")


@lru_cache(maxsize=1)
def git_commit() -> str | None:
    """The repository's HEAD commit (with '-dirty' if the work tree has changes), or None."""
    here = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                              text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=here, capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("-dirty" if dirty else "") if head else None


@lru_cache(maxsize=1)
def versions() -> dict:
    out = {"python": platform.python_version()}
    for pkg in ("twmr",) + _PACKAGES:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    return out


def provenance(config: dict | None = None, **extra) -> dict:
    """The metadata block stored with every table."""
    return {"config": config, "git_commit": git_commit(), "versions": versions(), **extra}


def jsonable(obj):
    """``obj`` in the form a table's metadata stores it (JSON): arrays as lists, NumPy scalars
    as Python ones, a non-finite float as its string (``'-inf'``), a path as its string."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, float) and not np.isfinite(obj):
        return str(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable (POSIX); a no-op where folders cannot be opened."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def remove_stale_temporaries(folder: str | os.PathLike) -> int:
    """Delete the temporary files (and folders) that a killed :func:`atomic_path` or
    :func:`staged_file` left in ``folder``."""
    n = 0
    for tmp in Path(folder).glob(".*.tmp"):
        with contextlib.suppress(OSError):
            if tmp.is_dir() and not tmp.is_symlink():
                shutil.rmtree(tmp)
            else:
                tmp.unlink()
            n += 1
    return n


@contextlib.contextmanager
def staged_file(path: str | os.PathLike):
    """Like :func:`atomic_path`, for a writer that needs the file's own name (one that picks
    the format by the suffix, as matplotlib does): yields ``path``'s name inside a temporary
    folder next to it, renamed over ``path`` only on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    folder = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        yield folder / path.name
        with open(folder / path.name, "rb") as fh:
            os.fsync(fh.fileno())
        os.chmod(folder / path.name, 0o644)
        os.replace(folder / path.name, path)
        _fsync_dir(path.parent)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike):
    """Yield a temporary path next to ``path``; rename it over ``path`` only on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o644)  # mkstemp makes 0600; results are for everyone to read
    try:
        yield Path(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise _renamed(exc, tmp, path) from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _renamed(exc: OSError, tmp: str, path: Path) -> OSError:
    """``exc`` with the temporary file's name replaced by the user's ``path`` (the name a
    full disk or a missing permission should be reported under)."""
    text = (exc.strerror or str(exc)).replace(str(tmp), str(path))
    if exc.errno is None:
        return OSError(f"{path}: {text}" if str(path) not in text else text)
    return OSError(exc.errno, text, str(path))


def _arrow_table(df: pd.DataFrame, meta: dict) -> pa.Table:
    """``df`` as the Arrow table that :func:`write_table` stores."""
    table = pa.Table.from_pandas(df, preserve_index=False)
    cols = column_metadata(table.column_names)
    schema = pa.schema([f.with_metadata({k.encode(): v.encode() for k, v in cols[f.name].items()})
                        if f.name in cols else f for f in table.schema],
                       metadata=table.schema.metadata)
    md = dict(schema.metadata or {})
    md[META_KEY] = json.dumps(jsonable(meta)).encode()
    return table.cast(schema).replace_schema_metadata(md)


def _write_parquet(table: pa.Table, where) -> None:
    """Parquet with dictionary encoding for the text columns only: a column of floats (a time
    series) is almost all distinct values, and trying a dictionary for it first costs most of
    the write and makes the file larger."""
    text = [f.name for f in table.schema if pa.types.is_string(f.type)
            or pa.types.is_large_string(f.type)]
    pq.write_table(table, where, use_dictionary=text)


def write_table(df: pd.DataFrame, path: str | os.PathLike, meta: dict) -> Path:
    """Write ``df`` to Parquet atomically, with ``meta`` as JSON in the schema metadata and,
    for every column of the registry :data:`pipeline.tables.COLUMNS`, its unit and one-line
    description as the column's field metadata (keys ``unit``, ``description``)."""
    table = _arrow_table(df, meta)
    with atomic_path(path) as tmp:
        _write_parquet(table, tmp)
    return Path(path)


def encode_table(df: pd.DataFrame, meta: dict) -> bytes:
    """The bytes of the Parquet file that :func:`write_table` writes for ``df`` and ``meta``:
    for a table encoded in one place (a worker) and written in another."""
    sink = pa.BufferOutputStream()
    _write_parquet(_arrow_table(df, meta), sink)
    return sink.getvalue().to_pybytes()


def schema_file(path: str | os.PathLike) -> Path | None:
    """The Parquet file whose schema describes table ``path``: the file itself, or of a dataset
    folder (a table of :mod:`pipeline.tableset`) its last part, the run committed last (None
    for an empty folder)."""
    path = Path(path)
    if not path.is_dir():
        return path
    parts = sorted(p for p in path.glob("*.parquet") if not p.name.startswith((".", "_")))
    return parts[-1] if parts else None


def describe(path) -> pd.DataFrame:
    """The columns of a Parquet table written by the pipeline: name, dtype, unit, description
    (read from the file's schema, so it describes the file as written).

    Parameters
    ----------
    path : a .parquet file or a table folder of :mod:`pipeline.tableset`

    Raises
    ------
    FileNotFoundError — ``path`` is a folder without parts (nothing describes it)
    """
    part = schema_file(path)
    if part is None:
        raise FileNotFoundError(f"{path}: a table folder without parts")
    schema = pq.read_schema(part)
    rows = []
    for f in schema:
        md = f.metadata or {}
        rows.append({"column": f.name, "type": str(f.type),
                     "unit": md.get(b"unit", b"").decode(),
                     "description": md.get(b"description", b"").decode()})
    return pd.DataFrame(rows)


def read_meta(path: str | os.PathLike) -> dict:
    """The ``twmr`` metadata block of a table written by :func:`write_table` (a file, or a
    dataset folder: see :func:`schema_file`)."""
    path = schema_file(path)
    if path is None:
        return {}
    md = pq.read_schema(path).metadata or {}
    return json.loads(md[META_KEY]) if META_KEY in md else {}
