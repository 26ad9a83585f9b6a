"""Image files of a folder in natural order, each checked to decode before anything is written."""
from __future__ import annotations

import errno
import os
from pathlib import Path

import cv2
import numpy as np

from vpr_msgs_py.dataset import image_order
from vpr_voter.importers.errors import DatasetImportError

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")


def image_files(folder: Path, notes: list[str] | None = None) -> list[Path]:
    """The images of `folder` in natural order (`vpr_msgs_py.dataset.image_order`: the last integer or
    decimal in each name; SEC.NANOSEC names whose order is ambiguous are refused); when some name holds
    no number they keep text order and a note says so. A symbolic link that loops or leads nowhere is
    refused, naming it (never skipped: a skipped image would shift every later id)."""
    folder = Path(folder)
    names = [p.name for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES] if folder.is_dir() else []
    if not names:
        raise DatasetImportError(f"{folder} holds no images ({', '.join(IMAGE_SUFFIXES)})")
    for name in names:
        try:
            os.stat(folder / name)
        except OSError as error:
            what = "is a symbolic link loop" if error.errno == errno.ELOOP else f"cannot be read ({error.strerror})"
            if error.errno == errno.ENOENT and (folder / name).is_symlink():
                what = f"is a symbolic link to {os.readlink(folder / name)}, which does not exist"
            raise DatasetImportError(f"{folder / name} {what}; remove it or point it at an image, "
                                     "nothing was written") from error
    try:
        ordered, natural = image_order(names)
    except ValueError as error:
        raise DatasetImportError(f"{folder}: {error}") from error
    if not natural and notes is not None:
        without = next(n for n in ordered if not any(c.isdigit() for c in n.rsplit(".", 1)[0]))
        notes.append(f"{folder}: some names hold no number (e.g. {without}), so the images keep text order "
                     "(0.jpg, 1.jpg, 10.jpg, 2.jpg ...); check that this is the recording's order")
    return [folder / n for n in ordered]


def image_format(path: Path) -> str:
    return "jpeg" if path.suffix.lower() in (".jpg", ".jpeg") else "png"


def decoded(path: Path) -> np.ndarray:
    """The image of `path` (BGR or gray uint8); raises DatasetImportError when it does not decode."""
    try:
        data = np.frombuffer(path.read_bytes(), np.uint8)
    except OSError as error:
        raise DatasetImportError(f"{path} cannot be read ({error.strerror or error}); fix or remove it, "
                                 "nothing was written") from error
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if len(data) else None
    if image is None:
        raise DatasetImportError(f"{path} does not decode as an image (empty, truncated or not a JPEG/PNG); "
                                 "replace or remove it, nothing was written")
    return image


def check_images(paths: list[Path]) -> None:
    """Every file decodes; else the first that does not is named."""
    for path in paths:
        decoded(path)
