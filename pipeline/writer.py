"""One writer discipline for every command that writes (tune, robustness, compare-tuners,
report): where it may write, the lock it holds meanwhile, and the leftovers it clears first.

- **Never into a snapshot.** The folders under ``.snapshots/`` of an experiment folder are
  written once, by a commit of :mod:`pipeline.tableset`, and deleted by a later one; a result
  written into one would lock the snapshot instead of the experiment, be missed by the report
  and vanish with the snapshot. :func:`experiment_folder` maps a path through ``.current`` to
  its experiment folder and refuses one inside ``.snapshots/`` in one line naming the
  experiment folder to give instead; :func:`output_file` and :func:`output_folder` refuse such
  outputs too, and outputs of the wrong kind (``--out x.csv`` for a Parquet table, a file where
  a folder goes).
- **One writer at a time.** :func:`writing` (and :func:`replacing`, for a folder replaced
  as a whole) holds the lock of the folder written (:mod:`pipeline.lock`) for the whole
  command, so a second writer waits (``--wait``) or is
  refused naming the first; nothing is written before the lock is held.
- **Leftovers cleared.** Under the lock, the temporaries of a killed writer (``.*.tmp`` files,
  stray link temporaries of a killed commit) are removed: no live writer can own them then.
  A report's staging folders are cleared by :func:`clear_staging`.
- Files are written by an atomic rename (:func:`pipeline.storage.atomic_path`) or by the
  table set's transaction, so a kill leaves the old file or the new one.
- **Nothing replaced unasked.** A report replaces only an earlier report
  (:func:`replaced_folder`); a tune replaces no results already in its folder, another
  configuration's or its own, without ``--force`` (:func:`check_tune_folder`).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path

from .errors import UserError
from .lock import experiment_lock, path_lock
from .storage import remove_stale_temporaries
from .tableset import CURRENT, SNAPSHOTS, has_tables


def _experiment_of(path: Path) -> tuple[Path, bool] | None:
    """(the experiment folder, whether ``path`` lies inside a snapshot) of a path through
    ``.current`` or ``.snapshots/``; None for any other path."""
    parts = Path(path).parts
    for i, part in enumerate(parts):
        if part in (CURRENT, SNAPSHOTS):
            return Path(*parts[:i]) if i else Path("."), part == SNAPSHOTS
    return None


def experiment_folder(path: str | os.PathLike, flag: str) -> Path:
    """The experiment folder that ``path`` (given to ``flag``) names: ``path`` itself, or of
    a path through ``.current``, its experiment folder (the same tables).

    Raises
    ------
    UserError — ``path`` lies inside ``.snapshots/`` (a snapshot may be stale and is never
        written): the message names the experiment folder to give instead
    """
    found = _experiment_of(Path(path))
    if found is None:
        return Path(path)
    folder, in_snapshot = found
    if in_snapshot:
        raise UserError(f"{flag} {path}: a snapshot inside the table set of {folder} (perhaps "
                        f"not the current one, and never written to): give {flag} {folder}")
    return folder


def refuse_snapshot(path: str | os.PathLike, flag: str) -> Path:
    """``path`` as given, unless it lies inside a table set's ``.snapshots/`` or
    ``.current`` (a place only a commit writes).

    Raises
    ------
    UserError — naming the experiment folder the path lies in
    """
    found = _experiment_of(Path(path))
    if found is not None:
        raise UserError(f"{flag} {path}: inside the table set of {found[0]}, which only twmr "
                        "tune's commits write: give a path outside its .current and "
                        ".snapshots")
    return Path(path)


def output_file(path: str | os.PathLike, flag: str, what: str,
                suffixes: tuple = (".parquet", ".pq")) -> Path:
    """An output file's path, refused when it lies in a snapshot, is a folder, or ends in
    another format's suffix than ``suffixes`` (``what`` names the content, e.g. 'the study's
    table').

    Raises
    ------
    UserError — one line naming ``flag`` and what to give instead
    """
    path = refuse_snapshot(path, flag)
    if path.suffix and path.suffix.lower() not in suffixes:
        raise UserError(f"{flag} {path}: {what} is written as Parquet, not {path.suffix}; "
                        f"give a name ending in {suffixes[0]}")
    if path.is_dir():
        raise UserError(f"{flag} {path}: a folder; give a file name ending in {suffixes[0]}")
    return path


def output_folder(path: str | os.PathLike, flag: str) -> Path:
    """An output folder's path, refused when it lies in a snapshot or names a file.

    Raises
    ------
    UserError — one line naming ``flag``
    """
    path = refuse_snapshot(path, flag)
    if path.exists() and not path.is_dir():
        raise UserError(f"{flag} {path}: a file, not a folder; give a folder (it is made if "
                        "missing)")
    return path


# What a report folder holds (pipeline.report.build), and how its README.md begins: a folder
# with anything else in it is not a report, and replacing it would delete that.
REPORT_ENTRIES = frozenset({"README.md", "headline.md", "figures", "tables", "data"})
REPORT_HEADING = "# twmr report"
# What a file browser or a notebook leaves in a folder it opened: not the user's work.
OS_LITTER = frozenset({".DS_Store", "Thumbs.db", "desktop.ini", ".ipynb_checkpoints"})


def _first_line(path: Path) -> str:
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            return fh.readline()
    except OSError:
        return ""


def replaced_folder(path: str | os.PathLike, flag: str, keep: Path) -> Path:
    """The folder a command replaces as a whole (a report), refused when replacing it would
    delete ``keep`` (the results it reads), a table set, or anything but an earlier report (a
    folder of :data:`REPORT_ENTRIES` with its README.md), and when it is the working folder or one
    above it (which a rename cannot move). Checked before any work, so that a refusal costs
    nothing.

    Raises
    ------
    UserError — one line naming ``flag``
    """
    path = output_folder(path, flag)
    inside = Path(os.path.abspath(keep)).is_relative_to(os.path.abspath(path))
    if inside or has_tables(path) or (path / SNAPSHOTS).exists():
        raise UserError(f"{flag} {path}: holds tune results ({keep if inside else path}), "
                        "which replacing it would delete: give another folder")
    if Path.cwd().resolve().is_relative_to(path.resolve()):
        raise UserError(f"{flag} {path}: is the working folder or holds it; the report "
                        "replaces its folder as a whole: give a folder of its own")
    held = sorted(p.name for p in path.iterdir() if p.name not in OS_LITTER) \
        if path.is_dir() else []
    others = [n for n in held if n not in REPORT_ENTRIES]
    readme = path / "README.md"
    # an earlier report always has its README.md: a folder without one is someone else's
    report = readme.is_file() and _first_line(readme).startswith(REPORT_HEADING)
    if others or (held and not report):
        shown = others or held
        what = ", ".join(shown[:3]) + (", ..." if len(shown) > 3 else "")
        raise UserError(f"{flag} {path}: holds {what} and is not a report (no README.md of "
                        "one); the report replaces its folder as a whole: give a new or "
                        "empty folder, or an earlier report's")
    return path


@contextlib.contextmanager
def writing(folder: str | os.PathLike, command: str, wait: bool = False):
    """Hold ``folder``'s lock (:func:`pipeline.lock.experiment_lock`) and clear the
    temporaries a killed writer left in it; yields the folder.

    Raises
    ------
    UserError — another process holds the folder (and ``wait`` is False)
    """
    with experiment_lock(folder, command, wait=wait) as held:
        # only under the lock: another writer's temporary files are live until it ends
        remove_stale_temporaries(held)
        yield held


def _sibling(folder: Path, kind: str) -> Path:
    return folder.parent / f".{folder.name}.{kind}"


@contextlib.contextmanager
def replacing(folder: str | os.PathLike, command: str, wait: bool = False):
    """Hold the lock of a folder that the command replaces as a whole by a rename (a report:
    built aside, then swapped in), an ``flock`` on its parent folder (which the rename leaves
    in place; two reports into one parent take turns), and clear the staging folders a
    killed run of it left (:func:`clear_staging`); yields the folder.

    Raises
    ------
    UserError — another process is replacing the folder (and ``wait`` is False)
    """
    folder = Path(folder)
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{folder}: cannot lock: {exc.strerror or exc}") from None
    with path_lock(folder.parent, _sibling(folder, "lock.json"), folder, command, wait):
        clear_staging(folder)
        yield folder


def staging_prefixes(folder: Path) -> tuple:
    """The name prefixes of the folders a report into ``folder`` is built and swapped in."""
    return (f".{folder.name}.tmp-", f".{folder.name}.old-")


def swap_folder(tmp: Path, out: Path) -> None:
    """Put the staged folder ``tmp`` in place of ``out``, each step one rename: ``out`` moves
    aside into a staging folder first, so that a crash leaves either the old or the new folder
    in place (and :func:`clear_staging` removes what is left beside it). ``tmp`` is made
    readable by all first (``tempfile.mkdtemp`` creates it 0700), as every other folder the
    tools write is."""
    os.chmod(tmp, 0o755)
    if out.exists():
        old = Path(tempfile.mkdtemp(prefix=staging_prefixes(out)[1], dir=out.parent))
        try:
            os.replace(out, old / out.name)
        except OSError:  # nothing moved: leave no empty staging folder beside ``out``
            shutil.rmtree(old, ignore_errors=True)
            raise
        os.replace(tmp, out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, out)


def clear_staging(folder: str | os.PathLike) -> int:
    """Delete the staging folders (``.<name>.tmp-XXXX``, ``.<name>.old-XXXX``) that a killed
    build of ``folder`` left beside it. Call it only under :func:`replacing`'s lock. Returns
    how many were deleted."""
    folder = Path(folder)
    if not folder.parent.is_dir():
        return 0
    n = 0
    for p in folder.parent.iterdir():
        if p.name.startswith(staging_prefixes(folder)) and p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
            n += 1
    return n


def check_tune_folder(out_dir: Path, exp, resume: bool, force: bool) -> None:
    """Before any run (under the folder's lock): refuse, without ``force``, to replace the
    results already in ``out_dir``, another configuration's or (without ``resume``) this
    one's, and say what will happen to a damaged table set or a missing checkpoint folder."""
    import sys

    import pandas as pd

    from .config import config_diff
    from .storage import jsonable
    from .tables import TABLES
    from .tableset import TableSetError, table_meta, validate

    intact = False
    if has_tables(out_dir):
        try:
            validate(out_dir, TABLES)
            intact = True
        except TableSetError as exc:
            if not resume and not force:
                hint = ("; give --resume to rebuild the tables from the checkpoints"
                        if "--resume" not in str(exc) else "")
                raise UserError(f"{exc}{hint}, or --force to start again") from None
            print(f"twmr tune: {exc}; " + ("the tables are rebuilt from the checkpoints"
                                           if resume else "--force: they are replaced"),
                  file=sys.stderr)
    if intact and (out_dir / "runs.parquet").exists() and not force:
        old = table_meta(out_dir)
        if old.get("config_hash") != exp.config_hash():
            cfg = old.get("config") or {}
            diff = config_diff(cfg, jsonable(exp.to_dict())) if cfg else []  # as stored
            raise UserError(
                f"{out_dir} holds the results of another configuration of '{exp.name}' "
                f"(config {old.get('config_hash')}: controllers {cfg.get('controllers')}, "
                f"seeds {cfg.get('seeds')}); this one (config {exp.config_hash()}"
                + (f", which differs in: {', '.join(diff)}" if diff else "") + ") would "
                "replace them: give another --out, or --force to replace them")
        if not resume:  # tuning from the start commits each new run over the set: a stop
            runs = pd.read_parquet(out_dir / "runs.parquet")
            done = int(runs["finished"].sum()) if "finished" in runs else len(runs)
            raise UserError(  # half-way would leave fewer runs than the folder holds now
                f"{out_dir} already holds this configuration's results ({done} of "
                f"{len(exp.controllers) * len(exp.seeds)} runs finished): --resume continues "
                "them (it does nothing when every run is finished), --force tunes them again "
                "from the start")
    ckpt = out_dir / "checkpoints"
    if resume and not (ckpt.is_dir() and any(ckpt.glob("*.pkl"))):
        print(f"twmr tune: --resume: no checkpoints in {ckpt}; starting every run afresh",
              file=sys.stderr)
