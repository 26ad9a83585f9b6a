"""Atomic output bags: written into a staging folder beside the target, renamed into place at the end.

The staging folder of output NAME is `.NAME.importing-XXXXXXXX`, holding the marker file `MARKER` (JSON:
written by vpr-import, the writer's host and process id). On any error (or Ctrl-C) the staging folder,
and any parent folder this module created, are removed, so a failed import leaves nothing behind and a
finished one appears whole; an OSError while writing (a full disk: ENOSPC) becomes a DatasetImportError
naming the output's folder. A run killed outright (kill -9) cannot clean up: the next import into NAME
removes the staging folders that carry the marker and whose writer is gone; it leaves all others alone.
"""
from __future__ import annotations

import errno
import json
import os
import shutil
import socket
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

from vpr_voter.importers.errors import DatasetImportError

STAGING_MARK = ".importing-"
MARKER = ".vpr-import"
WRITTEN_BY = "vpr-import"


def check_new_output(out: Path) -> None:
    """Refuse an existing output, or one whose nearest existing parent folder is not writable."""
    out = Path(out)
    if out.exists() or out.is_symlink():
        raise DatasetImportError(f"{out} exists already; remove it or choose another output folder")
    parent = out.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise DatasetImportError(f"cannot write {out}: {parent} is not a writable folder")


def write_error(out: Path, error: OSError) -> DatasetImportError:
    """The one-line error of an OSError while writing `out` (nothing was written)."""
    if error.errno in (errno.ENOSPC, errno.EDQUOT):
        return DatasetImportError(f"cannot write {out}: no space left in {out.absolute().parent} "
                                  f"({error.strerror or error}); free some space there or choose another output "
                                  "folder (nothing was written)")
    where = f" ({error.filename})" if error.filename else ""
    return DatasetImportError(f"{out} was not written: {error.strerror or error}{where}")


def writer_alive(marker: dict[str, Any]) -> bool:
    """Whether the process a staging folder's marker names as its writer (`pid` on `host`) may still be
    writing: False when the marker names no process (a finished or finishing write) or that process is gone
    from this host; True when it runs, or runs on another host (which cannot be checked). The one rule for
    stale staging folders of vpr-import and of vpr-evaluate (`evaluation.output`)."""
    pid, host = marker.get("pid"), marker.get("host")
    if not isinstance(pid, int):
        return False
    if host != socket.gethostname():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_staging(out: Path) -> list[Path]:
    """Remove the staging folders of `out` that carry vpr-import's marker and whose writer is gone."""
    removed = []
    parent = Path(out).absolute().parent
    for path in parent.iterdir() if parent.is_dir() else ():
        if path.name.startswith(f".{out.name}{STAGING_MARK}") and path.is_dir() and not path.is_symlink():
            try:
                marker = json.loads((path / MARKER).read_text())
            except (OSError, ValueError):
                continue
            if isinstance(marker, dict) and marker.get("written_by") == WRITTEN_BY and not writer_alive(marker):
                shutil.rmtree(path, ignore_errors=True)
                removed.append(path)
    return removed


@contextmanager
def staged_bag(out: Path) -> Iterator[Path]:
    """Yield the path to write the bag to (named like `out`, so its .mcap file is too); on success it
    becomes `out`, on any error nothing remains (module docstring)."""
    out = Path(out)
    check_new_output(out)
    created: list[Path] = []
    parent = out.absolute().parent
    staging = None
    try:
        for folder in reversed([parent, *parent.parents]):
            if not folder.exists():
                folder.mkdir()
                created.append(folder)
        remove_stale_staging(out)
        staging = Path(tempfile.mkdtemp(prefix=f".{out.name}{STAGING_MARK}", dir=parent))
        marker = {"written_by": WRITTEN_BY, "host": socket.gethostname(), "pid": os.getpid()}
        (staging / MARKER).write_text(json.dumps(marker, sort_keys=True) + "\n")
        yield staging / out.name
        if out.exists():
            raise DatasetImportError(f"{out} appeared while importing; the import was not moved onto it")
        os.rename(staging / out.name, out)
        shutil.rmtree(staging, ignore_errors=True)
    except OSError as error:
        _remove(staging, created)
        raise write_error(out, error) from error
    except BaseException:
        _remove(staging, created)
        raise


def _remove(staging: Path | None, created: list[Path]) -> None:
    if staging is not None:
        shutil.rmtree(staging, ignore_errors=True)
    for folder in reversed(created):
        try:
            folder.rmdir()
        except OSError:
            pass
