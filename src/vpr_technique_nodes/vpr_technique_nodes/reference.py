"""Reference sets: the images of a reference map, from an image folder or a map (or dataset) bag."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vpr_msgs_py.bags import BagError, is_bag
from vpr_msgs_py.dataset import image_order
from vpr_msgs_py.dataset_bags import read_reference_map
from vpr_technique_nodes.technique import TechniqueError

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".ppm", ".pgm")


@dataclass
class ReferenceSet:
    """Images indexed by reference id (0..n-1), the set's name, and the places' poses when known."""

    name: str
    images: list[np.ndarray]
    poses: list[tuple[float, ...] | None] = field(default_factory=list)  # (x, y, z, qx, qy, qz, qw)


def load_reference(source: str | Path, name: str = "") -> ReferenceSet:
    """The reference set of a map or dataset bag (its /vpr/reference/image messages, either layout of
    `vpr_msgs_py.dataset`) or of an image folder (its images in natural order, as `vpr-import folder`
    numbers them). Raises TechniqueError saying what is wrong."""
    import cv2

    path = Path(source)
    if not str(source):
        raise TechniqueError("no reference set: set the `reference` parameter to a map bag or an image folder")
    if is_bag(path):
        try:
            found = read_reference_map(path, name)
        except BagError as error:
            raise TechniqueError(f"cannot load the reference set from {path}: {error}") from error
        return ReferenceSet(found.reference_set, found.images, found.poses)
    if not path.is_dir():
        raise TechniqueError(f"reference {path} is neither a dataset bag nor a folder of images")
    try:
        names, _ = image_order(p.name for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    except ValueError as error:
        raise TechniqueError(f"reference folder {path}: {error}") from error
    if not names:
        raise TechniqueError(f"reference folder {path} holds no images ({', '.join(IMAGE_SUFFIXES)})")
    images = []
    for file_name in names:
        image = cv2.imread(str(path / file_name), cv2.IMREAD_COLOR)
        if image is None:
            raise TechniqueError(f"cannot read reference image {path / file_name}")
        images.append(image)
    return ReferenceSet(name or f"{path.parent.name}/{path.name}", images, [None] * len(images))
