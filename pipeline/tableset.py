"""The tables of an experiment folder as one transaction: snapshots of per-run part files,
switched by one atomic rename, and a validated reader.

Layout of ``results/<experiment>/`` (``pandas.read_parquet`` reads each table folder)::

    .snapshots/000007/manifest.json       the parts of every table, with rows, bytes, sha256
    .snapshots/000007/runs.parquet/0000-afsmc-s1.parquet ...   one part per run, in run order
    .current -> .snapshots/000007         the commit point: a symlink, replaced atomically
    manifest.json -> .current/manifest.json
    runs.parquet -> .current/runs.parquet (and generations, evaluations, metrics,
                                           trajectories alike)
    .staging/                             during a tune: parts its workers encoded

A commit puts the new run's parts (O(its rows)) into a fresh snapshot folder, hard-links the
parts it keeps from the current one (no copy), writes the manifest, fsyncs, and only then points
``.current`` at it with one ``os.replace``. A part is best encoded by the worker that computed
its rows (:func:`encode_part`: the Arrow conversion, the Parquet encoding and the file's fsync
there), so that the commit, one at a time in the writing process, only renames it into place.
A kill at any step leaves ``.current`` on the old snapshot or the new one, complete either
way; the folder a killed commit left behind is deleted by the next writer (under the
experiment lock, :mod:`pipeline.lock`). The snapshot before the current one is kept, so a
reader that resolved ``.current`` just before a commit can finish.

:func:`validate` (and :func:`read_tables`, which reads the snapshot it validated) checks a
folder against its manifest (the file list, each part's size, sha256 and row count) and raises
a one-line :class:`TableSetError` naming the damaged file. A folder of single-file tables
without a manifest (written before this layout) is still read, each file checked to be a
readable Parquet table.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq

from .errors import UserError
from .storage import _fsync_dir, encode_table, jsonable, read_meta

MANIFEST = "manifest.json"
CURRENT = ".current"
SNAPSHOTS = ".snapshots"
FORMAT = 1
STAGING = ".staging"   # the parts that workers encoded, until a commit renames them


class TableSetError(UserError):
    """A table set that does not agree with its manifest (one line naming the file)."""


def sha256(path: Path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _symlink(target: str, path: Path) -> None:
    """Point ``path`` at ``target`` atomically (a new symlink renamed over it)."""
    tmp = path.with_name(f".{path.name}.link.tmp")
    with contextlib.suppress(FileNotFoundError):
        tmp.unlink()
    os.symlink(target, tmp)
    try:
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _snapshot_number(p: Path) -> int:
    return int(p.name) if p.name.isdigit() else -1


@dataclass(frozen=True)
class Part:
    """One run's rows of one table, encoded as a Parquet file (:func:`encode_part`): its
    bytes in memory (``data``), or a file staged at ``path`` (written and fsynced), which a
    commit renames into its snapshot."""

    rows: int
    size: int       # [bytes]
    sha256: str
    data: bytes | None = None
    path: Path | None = None


def encode_part(df: pd.DataFrame, meta: dict, staged: Path | None = None) -> Part:
    """``df`` encoded as a table part with ``meta`` (:func:`pipeline.storage.encode_table`).
    With ``staged``, a path in the folder of :meth:`TableWriter.staging`, the bytes are written
    and fsynced there; otherwise they travel in the part (from a worker that may not see this
    machine's files)."""
    data = encode_table(df, meta)
    part = Part(len(df), len(data), hashlib.sha256(data).hexdigest())
    if staged is None:
        return replace(part, data=data)
    _write_synced(staged, data)
    return replace(part, path=staged)


def encode_parts(folder: str | os.PathLike, run_id: str, frames: dict, meta: dict,
                 staging: Path | None = None) -> dict:
    """{table: :class:`Part`} of one run's ``frames`` ({table: DataFrame}), each encoded by
    :func:`encode_part` with ``meta`` and the table's name, staged in ``staging`` (the folder of
    :meth:`TableWriter.staging`) when given.

    Raises
    ------
    OSError — naming the experiment ``folder`` and the run, as a failed commit does
    """
    try:
        return {t: encode_part(df, {**meta, "table": t}, None if staging is None
                               else staging / f"{run_id}.{t}.parquet")
                for t, df in frames.items()}
    except OSError as exc:
        raise _commit_error(folder, run_id, exc) from None


def _commit_error(folder, run_id: str, exc: OSError) -> OSError:
    """``exc`` as the error of committing ``run_id``'s tables to ``folder`` (the user's folder,
    not a snapshot's or the staging folder's inner file)."""
    return OSError(exc.errno, f"{folder}: cannot commit the tables of {run_id}: "
                   f"{exc.strerror or exc}")


def _write_synced(path: Path, data: bytes) -> None:
    with open(path, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


class TableWriter:
    """Commit the runs of one ``tune`` invocation to ``folder``, one run per commit.

    Each commit holds every run committed so far by this writer (the tables of a tune are those
    of its own runs, as before), the earlier runs' parts hard-linked from the last snapshot.
    The caller must hold the folder's lock.

    Parameters
    ----------
    folder : the experiment folder
    tables : the table names, in order (the keys of :func:`pipeline.tables.experiment_tables`)
    """

    def __init__(self, folder: str | os.PathLike, tables: tuple):
        self.folder = Path(folder)
        self.tables = tuple(tables)
        self.parts: dict = {t: [] for t in self.tables}   # table -> [part record]
        self.snapshot: Path | None = None

    def staging(self) -> Path:
        """An empty folder for parts encoded elsewhere (:func:`encode_part`'s ``staged``), in
        the experiment folder's file system so that a commit renames them; what a killed
        writer left there is deleted. :meth:`close` removes it."""
        path = self.folder / STAGING
        shutil.rmtree(path, ignore_errors=True)
        path.mkdir(parents=True)
        return path

    def close(self) -> None:
        """Remove the staging folder and the parts left in it (of runs never committed);
        call it when no worker writes there any more."""
        shutil.rmtree(self.folder / STAGING, ignore_errors=True)

    def commit(self, run_id: str, frames: dict, meta: dict,
               rewrite: dict | None = None) -> Path:
        """Add (or replace) the run ``run_id``: ``frames`` is {table: its rows}, each a
        DataFrame (encoded here, with ``meta`` and the table's name as its provenance) or a
        :class:`Part` encoded already; ``meta`` is the provenance stored in the manifest.
        ``rewrite`` is {other run_id: {table: rows}}: parts of runs committed before that
        change with this one (the runs table's ``chosen`` flags), written anew in the same
        snapshot. Returns the new snapshot folder.

        Raises
        ------
        OSError — naming the experiment folder (not a snapshot's inner file) and the run; the
            current set is then unchanged
        """
        try:
            return self._commit(run_id, frames, meta, rewrite or {})
        except OSError as exc:
            raise _commit_error(self.folder, run_id, exc) from None

    def _commit(self, run_id: str, frames: dict, meta: dict, rewrite: dict) -> Path:
        # Nothing refers to the new snapshot folder until .current does, so its files are
        # written in place (a killed commit's folder fails validation and is deleted by the
        # next writer), and made durable by one round of fsyncs just before the switch.
        snaps = self.folder / SNAPSHOTS
        snaps.mkdir(parents=True, exist_ok=True)
        number = max([_snapshot_number(p) for p in snaps.iterdir()] + [0]) + 1
        snap = snaps / f"{number:06d}"
        snap.mkdir()
        parts = {}
        for t in self.tables:
            (snap / f"{t}.parquet").mkdir()
            kept = []
            for p in self.parts[t]:
                if p["run_id"] == run_id:
                    continue
                new = rewrite.get(p["run_id"], {}).get(t)
                if new is None:
                    os.link(self.snapshot / f"{t}.parquet" / p["file"],
                            snap / f"{t}.parquet" / p["file"])
                    kept.append(p)
                else:
                    kept.append({**p, **_place(new, snap / f"{t}.parquet" / p["file"],
                                               {**meta, "table": t})})
            name = f"{len(kept):04d}-{run_id}.parquet"
            parts[t] = kept + [{"file": name, "run_id": run_id,
                                **_place(frames[t], snap / f"{t}.parquet" / name,
                                         {**meta, "table": t})}]
        try:
            previous = _snapshot_number(Path(os.readlink(self.folder / CURRENT)))
        except OSError:
            previous = None
        manifest = {"format": FORMAT, "snapshot": number, "previous": previous,
                    "meta": jsonable(meta),
                    "tables": {t: {"rows": sum(p["rows"] for p in parts[t]),
                                   "parts": parts[t]} for t in self.tables}}
        _write_synced(snap / MANIFEST, json.dumps(manifest, indent=1).encode("utf-8"))
        for t in self.tables:
            _fsync_dir(snap / f"{t}.parquet")
        _fsync_dir(snap)
        _fsync_dir(snaps)
        self._link_tables()  # dangling until the first commit: no table yet, as before it
        aside = _move_plain_current(self.folder)
        _symlink(f"{SNAPSHOTS}/{snap.name}", self.folder / CURRENT)   # the commit
        _fsync_dir(self.folder)
        if aside is not None:
            shutil.rmtree(aside, ignore_errors=True)
        self.parts = parts
        self.snapshot = snap
        remove_old_snapshots(self.folder)
        return snap

    def _link_tables(self) -> None:
        """Make the user-facing paths (``runs.parquet``, ``manifest.json``) point through
        ``.current``; replaces the single files of the older layout (not atomically: a kill
        there leaves the older tables gone, the checkpoints rebuild them)."""
        changed = False
        for name in [f"{t}.parquet" for t in self.tables] + [MANIFEST]:
            path, target = self.folder / name, f"{CURRENT}/{name}"
            if path.is_symlink() and os.readlink(path) == target:
                continue
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            _symlink(target, path)
            changed = True
        if changed:
            _fsync_dir(self.folder)


def _place(rows, path: Path, meta: dict) -> dict:
    """Put one run's rows of a table at ``path`` in a new snapshot: a DataFrame encoded with
    ``meta``, a :class:`Part`'s bytes written, or its staged file renamed (file data fsynced,
    the folder's entry not yet). Returns the manifest's record of it (rows, bytes, sha256)."""
    if isinstance(rows, pd.DataFrame):
        rows = encode_part(rows, meta)
    if rows.path is not None:
        os.replace(rows.path, path)
    else:
        _write_synced(path, rows.data)
    return {"rows": rows.rows, "bytes": rows.size, "sha256": rows.sha256}


def remove_old_snapshots(folder: str | os.PathLike) -> int:
    """Delete every snapshot of ``folder`` but the current one and the one it replaced (a
    reader may still be on it): older ones, and those of a killed commit. Nothing is deleted
    while ``.current`` is not a link to a snapshot with a readable manifest (a plain folder, a
    dangling or missing link): the snapshots are then what the set is repaired from (see
    :func:`repair_current`). Call it only under the folder's lock. Returns how many were
    deleted."""
    folder = Path(folder)
    snaps = folder / SNAPSHOTS
    if not snaps.is_dir():
        return 0
    try:
        current = snaps / Path(os.readlink(folder / CURRENT)).name
        previous = json.loads((current / MANIFEST).read_text(encoding="utf-8"))["previous"]
        kept = {_snapshot_number(current), -1 if previous is None else int(previous)}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return 0
    n = 0
    for p in snaps.iterdir():
        if _snapshot_number(p) not in kept:
            shutil.rmtree(p, ignore_errors=True)
            n += 1
    return n


def _move_plain_current(folder: Path) -> Path | None:
    """Rename a ``.current`` that is not a symlink (a folder of a ``cp -rL`` copy) to a
    temporary name, so that the commit's symlink can take its place; returns that name."""
    cur = folder / CURRENT
    if cur.is_symlink() or not cur.exists():
        return None
    aside = folder / f".{CURRENT}.{os.getpid()}.old.tmp"
    os.replace(cur, aside)
    return aside


def _snapshots(folder: Path) -> list:
    """The snapshot folders of ``folder``, oldest first."""
    snaps = folder / SNAPSHOTS
    if not snaps.is_dir():
        return []
    return sorted((p for p in snaps.iterdir() if _snapshot_number(p) >= 0 and p.is_dir()),
                  key=_snapshot_number)


def current_problem(folder: str | os.PathLike) -> str | None:
    """What is wrong with the commit point of ``folder``'s table set, as a phrase ('missing',
    'a plain folder, not a link', 'points at .snapshots/000009, which is gone'), or None
    when it is sound or the folder has no such set (no tables yet, the single-file layout, a
    copy without symlinks)."""
    folder = Path(folder)
    cur = folder / CURRENT
    through = [p for p in (folder / MANIFEST, folder / "runs.parquet")
               if p.is_symlink() and Path(os.readlink(p)).parts[:1] == (CURRENT,)]
    if cur.is_symlink():
        if not cur.exists():
            return f"points at {os.readlink(cur)}, which is gone"
        return None
    if not through:
        return None
    if cur.exists():
        return f"a plain {'folder' if cur.is_dir() else 'file'}, not the link to a snapshot"
    return "missing"


def has_tables(folder: str | os.PathLike) -> bool:
    """Whether ``folder`` holds a table set, even a broken one (its user-facing paths may be
    links that dangle)."""
    folder = Path(folder)
    return any(p.exists() or p.is_symlink()
               for p in (folder / "runs.parquet", folder / MANIFEST, folder / CURRENT))


def check_current(folder: str | os.PathLike) -> None:
    """Raise :class:`TableSetError` naming ``.current`` when :func:`current_problem` finds
    something wrong with it (the snapshots it could be repaired from are listed)."""
    folder = Path(folder)
    problem = current_problem(folder)
    if problem is None:
        return
    snaps = [p.name for p in _snapshots(folder)]
    there = (f"snapshots {', '.join(snaps)} are in {folder / SNAPSHOTS}" if snaps
             else "no snapshot is left")
    raise TableSetError(f"{folder / CURRENT}: {problem} (the commit point of the table set; "
                        f"{there}): twmr tune --resume repairs it from the snapshots and the "
                        "checkpoints")


def repair_current(folder: str | os.PathLike, tables: tuple) -> str | None:
    """Under the folder's lock: make ``.current`` a link to the newest snapshot that
    validates. A plain folder in its place is first kept as the newest snapshot (so that
    nothing is lost); with no valid snapshot ``.current`` is removed, and the tables are then
    rebuilt from the checkpoints. Returns a one-line account, or None when nothing was wrong.
    """
    folder = Path(folder)
    problem = current_problem(folder)
    if problem is None:
        return None
    cur = folder / CURRENT
    adopted = None
    if not cur.is_symlink() and cur.is_dir():
        number = max([_snapshot_number(p) for p in _snapshots(folder)] + [0]) + 1
        (folder / SNAPSHOTS).mkdir(exist_ok=True)
        adopted = folder / SNAPSHOTS / f"{number:06d}"
        os.replace(cur, adopted)
    elif cur.is_symlink() or cur.exists():
        cur.unlink()
    for snap in reversed(_snapshots(folder)):
        _symlink(f"{SNAPSHOTS}/{snap.name}", cur)
        try:
            validate(folder, tables)
        except TableSetError:
            cur.unlink()
            continue
        _fsync_dir(folder)
        kept = f"kept as {SNAPSHOTS}/{adopted.name}; " if adopted is not None else ""
        return f"{cur} was {problem}: {kept}it now points at {SNAPSHOTS}/{snap.name}"
    _fsync_dir(folder)
    return f"{cur} was {problem} and no snapshot is intact: the tables are rebuilt"


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


def _root(folder: Path) -> Path:
    """Where the current snapshot's files are: ``.current`` resolved once (so that a commit
    meanwhile cannot mix two snapshots), or the folder itself (a copy without symlinks)."""
    cur = folder / CURRENT
    return cur.resolve() if cur.is_symlink() or cur.is_dir() else folder


def read_manifest(folder: str | os.PathLike) -> tuple[Path, dict] | None:
    """(the snapshot folder, its manifest) of an experiment folder; None when it has no
    manifest (the older single-file layout, or no tables yet).

    Raises
    ------
    TableSetError — the manifest is there but unreadable
    """
    check_current(folder)
    root = _root(Path(folder))
    path = root / MANIFEST
    if not path.exists():
        if (Path(folder) / CURRENT).is_symlink():
            raise TableSetError(f"{Path(folder) / MANIFEST}: missing (the table set's "
                                "manifest; re-run twmr tune --resume to rebuild it)")
        return None
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
        if manifest.get("format") != FORMAT or not isinstance(manifest.get("tables"), dict):
            raise ValueError(f"not a format-{FORMAT} manifest")
    except (OSError, ValueError, AttributeError) as exc:
        raise TableSetError(f"{Path(folder) / MANIFEST}: unreadable manifest ({exc})") from None
    return root, manifest


def _check_part(path: Path, shown: Path, rec: dict) -> None:
    if not path.is_file():
        raise TableSetError(f"{shown}: missing (listed in the manifest)")
    size = path.stat().st_size
    if size != rec["bytes"]:
        raise TableSetError(f"{shown}: {size} bytes, the manifest says {rec['bytes']} "
                            f"({'truncated' if size < rec['bytes'] else 'changed'})")
    if sha256(path) != rec["sha256"]:
        raise TableSetError(f"{shown}: its sha256 differs from the manifest's (changed or "
                            "corrupted)")
    rows = pq.read_metadata(path).num_rows
    if rows != rec["rows"]:
        raise TableSetError(f"{shown}: {rows} rows, the manifest says {rec['rows']}")


def _check_legacy(path: Path) -> None:
    try:
        pq.read_metadata(path)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is reported the same way
        raise TableSetError(f"{path}: not a readable Parquet table ({exc})") from None


def validate(folder: str | os.PathLike, tables: tuple) -> dict | None:
    """Check every table of ``tables`` in ``folder`` against the manifest (or, without one,
    that each single file is a readable Parquet table).

    Returns
    -------
    dict or None — the manifest (None for the older layout)

    Raises
    ------
    TableSetError — one line naming the first damaged, missing or foreign file
    """
    folder = Path(folder)
    found = read_manifest(folder)
    if found is None:
        for t in tables:
            path = folder / f"{t}.parquet"
            if not path.exists():
                raise TableSetError(f"{path}: missing (the experiment {folder.name!r} is "
                                    "incomplete; re-run twmr tune)")
            _check_legacy(path)
        return None
    root, manifest = found
    for t in tables:
        shown = folder / f"{t}.parquet"
        entry = manifest["tables"].get(t)
        if entry is None:
            raise TableSetError(f"{folder / MANIFEST}: lists no table {t!r}")
        if not (root / f"{t}.parquet").is_dir():
            raise TableSetError(f"{shown}: missing (listed in the manifest)")
        listed = {p["file"] for p in entry["parts"]}
        for f in sorted((root / f"{t}.parquet").iterdir()):
            if not f.name.startswith((".", "_")) and f.name not in listed:
                raise TableSetError(f"{shown / f.name}: not in the manifest (a part of "
                                    "another run)")
        for rec in entry["parts"]:
            _check_part(root / f"{t}.parquet" / rec["file"], shown / rec["file"], rec)
    _check_agreement(folder, manifest)
    return manifest


def _check_agreement(folder: Path, manifest: dict) -> None:
    """The tables of a set hold the same runs, in the same order (each commit adds one part to
    every table), and those runs are the first ones of the run order of the config that wrote
    them (controllers x seeds: a tune commits its runs in that order), each with its
    checkpoint when the folder keeps checkpoints.

    Raises
    ------
    TableSetError — naming the table or the run that disagrees
    """
    from .tables import run_id

    tables = manifest["tables"]
    runs = {t: [p.get("run_id") for p in e.get("parts", [])] for t, e in tables.items()}
    if not runs:
        return
    # the run list most tables hold is the reference: the odd table out is the damaged one
    ref = list(Counter(tuple(r) for r in runs.values()).most_common(1)[0][0])
    others = [t for t in runs if runs[t] == ref]
    for t, e in tables.items():
        if runs[t] != ref:
            lacks = [r for r in ref if r not in runs[t]]
            extra = [r for r in runs[t] if r not in ref]
            what = (f"lacks the run {lacks[0]}" if lacks else
                    f"holds the run {extra[0]}" if extra else "holds its runs in another order")
            raise TableSetError(f"{folder / f'{t}.parquet'}: {what}, unlike "
                                f"{others[0] if others else 'the other tables'}.parquet (the "
                                "tables of one set hold the same runs; a part removed with its "
                                "manifest entry?): twmr tune --resume rebuilds the set from "
                                "the checkpoints")
        if e.get("rows") != sum(p.get("rows", 0) for p in e.get("parts", [])):
            raise TableSetError(f"{folder / MANIFEST}: the rows of {t} do not add up")
    config = (manifest.get("meta") or {}).get("config")
    if not isinstance(config, dict):
        return
    try:
        order = [run_id(c, s) for c in config["controllers"] for s in config["seeds"]]
    except (KeyError, TypeError):
        return
    ckpt = folder / "checkpoints"
    for i, rid in enumerate(ref):
        if i >= len(order) or order[i] != rid:
            expected = order[i] if i < len(order) else None
            if rid not in order:
                why = f"holds the run {rid}, which its config does not ask for"
            else:
                there = (f" (its checkpoint {ckpt / f'{expected}.pkl'} is there)"
                         if (ckpt / f"{expected}.pkl").exists() else "")
                why = f"holds the run {rid} but not {expected}, which comes before it{there}"
            raise TableSetError(f"{folder / MANIFEST}: the set {why}: twmr tune --resume "
                                "rebuilds the set from the checkpoints")
        if ckpt.is_dir() and not (ckpt / f"{rid}.pkl").exists():
            raise TableSetError(f"{ckpt / f'{rid}.pkl'}: missing, though the tables hold the "
                                f"run {rid} (the checkpoints and the tables disagree): twmr tune "
                                "--resume reruns it")


def read_tables(folder: str | os.PathLike, tables: tuple, columns: dict | None = None,
                check: tuple | None = None) -> dict:
    """Validate ``folder`` (see :func:`validate`) and read ``tables`` from the one snapshot
    it validated.

    Parameters
    ----------
    folder : the experiment folder
    tables : names of the tables to read
    columns : {table: list of columns}, optional — read only those of a table
    check : names of the tables to validate (default: ``tables``)

    Returns
    -------
    dict — {table: DataFrame}
    """
    folder = Path(folder)
    manifest = validate(folder, tables if check is None else check)
    root = _root(folder) if manifest is not None else folder
    columns = columns or {}
    out = {}
    for t in tables:
        try:
            out[t] = pd.read_parquet(root / f"{t}.parquet", columns=columns.get(t))
        except Exception as exc:  # noqa: BLE001 - e.g. a column a foreign table lacks
            raise TableSetError(f"{folder / f'{t}.parquet'}: cannot read ({exc})") from None
    return out


def table_meta(folder: str | os.PathLike, table: str = "runs") -> dict:
    """The provenance of the latest commit (the manifest's), or of the single-file table."""
    found = read_manifest(folder)
    if found is not None:
        return {**found[1].get("meta", {}), "table": table}
    return read_meta(Path(folder) / f"{table}.parquet")
