"""The report's output folder, written so that nothing the tool did not write is ever deleted.

A report is built in a staging folder `.NAME.report.XXXXXXXX` beside the output folder NAME and
renamed into place when complete. Report and staging folders carry the marker file `MARKER` (JSON:
the files vpr-evaluate wrote there and, while a run is still writing, that run's host and process
id). `--out NAME` may name a new folder, an empty one, or an earlier report: a folder with the
marker holding only the files the marker lists. Anything else is refused before any computing.
Staging folders left by a killed run (with the marker, and their writer gone) are removed by the
next run into the same folder; others are left alone. A write that fails (a full disk, say) removes
the staging folder and is one `cannot_write` line.
"""
from __future__ import annotations

import errno
import json
import os
import secrets
import shutil
import socket
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

from vpr_voter.evaluation.errors import EvaluationError
from vpr_voter.importers.output import writer_alive

MARKER = ".vpr-evaluate"
STAGING = ".report."  # staging folders are named "." + output name + STAGING + random suffix
WRITTEN_BY = "vpr-evaluate"


def read_marker(folder: Path) -> dict[str, Any] | None:
    """The marker of `folder`, or None when it has none (or one vpr-evaluate did not write)."""
    try:
        marker = json.loads((folder / MARKER).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(marker, dict) or marker.get("written_by") != WRITTEN_BY or not isinstance(marker.get("files"), list):
        return None
    return marker


def write_marker(folder: Path, files: list[str], writer: bool = False) -> None:
    """Mark `folder` as vpr-evaluate's, listing `files`; `writer` adds this process's host and id."""
    marker: dict[str, Any] = {"written_by": WRITTEN_BY, "files": sorted(files)}
    if writer:
        marker.update(host=socket.gethostname(), pid=os.getpid())
    (folder / MARKER).write_text(json.dumps(marker, sort_keys=True) + "\n")


def foreign_entries(folder: Path) -> list[str]:
    """Names in `folder` that vpr-evaluate did not write (every name, when the folder has no marker)."""
    marker = read_marker(folder)
    ours = set(marker["files"]) | {MARKER} if marker else set()
    return sorted(p.name for p in folder.iterdir() if p.name not in ours)


def check_output(out: str | Path) -> Path:
    """The absolute output folder, once it is known that a report may be written there.

    Refuses a file, the root, or a non-empty folder that is not an earlier report; creates the
    parent folders; removes stale staging folders; proves that the parent is writable by creating
    (and removing) a staging folder. Raises EvaluationError saying what to do.
    """
    out = Path(out).expanduser().resolve()
    if not out.name:
        raise EvaluationError(f"--out {out}: name a folder for the report, not the file system root")
    if out.exists() and not out.is_dir():
        raise EvaluationError(f"--out {out} is a file; name a folder for the report")
    if out.is_dir():
        foreign = foreign_entries(out)
        if foreign:
            what = ("is an earlier report that also holds files vpr-evaluate did not write" if read_marker(out)
                    else "is a folder that is not an earlier report of vpr-evaluate")
            listed = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
            raise EvaluationError(f"--out {out} {what} ({listed}); vpr-evaluate replaces only its own reports and "
                                  "deletes nothing else: name a new or empty folder")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_staging(out)
        shutil.rmtree(new_staging(out))
    except OSError as error:
        raise EvaluationError(f"cannot write the report {out}: {error.strerror or error} ({error.filename}); the report is "
                              f"written in {out.parent} first and renamed, so that folder must be writable") from error
    return out


def new_staging(out: Path) -> Path:
    """A new, marked staging folder beside `out` (this process named as its writer)."""
    while True:
        staging = out.parent / f".{out.name}{STAGING}{secrets.token_hex(4)}"
        try:
            staging.mkdir()  # with the user's umask, unlike tempfile.mkdtemp's 0700
            break
        except FileExistsError:
            continue
    try:
        write_marker(staging, [], writer=True)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return staging


def cannot_write(what: str, error: OSError) -> EvaluationError:
    """The one-line error of a failed write of `what` (e.g. "the report DIR"): why, and in which file."""
    full = error.errno in (errno.ENOSPC, errno.EDQUOT)
    why = "no space left on the device" if error.errno == errno.ENOSPC else error.strerror or str(error)
    file = f" (writing {Path(error.filename).name})" if error.filename else ""
    advice = "free some space, or write elsewhere" if full else "check that the folder is writable"
    return EvaluationError(f"cannot write {what}: {why}{file}; nothing was written: {advice}")


def remove_stale_staging(out: Path) -> list[Path]:
    """Remove the staging folders of `out` that carry the marker and whose writer is gone."""
    removed = []
    for path in out.parent.iterdir():
        if path.name.startswith(f".{out.name}{STAGING}") and path.is_dir() and not path.is_symlink():
            marker = read_marker(path)
            if marker is not None and not writer_alive(marker):
                shutil.rmtree(path, ignore_errors=True)
                removed.append(path)
    return removed


def commit(staging: Path, out: Path) -> None:
    """Move the complete `staging` folder to `out`, replacing `out` when it is empty or an earlier report."""
    write_marker(staging, [p.name for p in staging.iterdir() if p.name != MARKER])
    if out.is_dir() and any(out.iterdir()):
        foreign = foreign_entries(out)
        if foreign:  # written there while this report was computed
            raise EvaluationError(f"--out {out} now holds files vpr-evaluate did not write ({', '.join(foreign[:5])}); "
                                  "the report was not written")
        aside = staging.with_name(staging.name + ".old")
        os.rename(out, aside)
        try:
            os.rename(staging, out)
        except BaseException:
            os.rename(aside, out)
            raise
        shutil.rmtree(aside, ignore_errors=True)
    else:
        os.replace(staging, out)  # a new folder, or over an empty one



@contextmanager
def staged(out: Path) -> Iterator[Path]:
    """A new staging folder for the report `out`, committed to `out` when the block completes; when it raises,
    the staging folder is removed, and a failed write (OSError) becomes `cannot_write`'s one line."""
    staging: Path | None = None
    try:
        staging = new_staging(out)
        yield staging
        commit(staging, out)
    except BaseException as error:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
        if isinstance(error, OSError):
            raise cannot_write(f"the report {out}", error) from error
        raise
