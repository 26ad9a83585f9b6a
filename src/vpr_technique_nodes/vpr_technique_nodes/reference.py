"""Reference sets: the images of a reference map, from an image folder or a dataset bag."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vpr_msgs_py.bags import BagError, is_bag, read_messages
from vpr_msgs_py.dataset import REFERENCE_TOPIC
from vpr_msgs_py.images import ImageError, decode_compressed, decode_image
from vpr_technique_nodes.technique import TechniqueError

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".ppm", ".pgm")


@dataclass
class ReferenceSet:
    """Images indexed by reference id (0..n-1), the set's name, and the places' poses when known."""

    name: str
    images: list[np.ndarray]
    poses: list[tuple[float, ...] | None] = field(default_factory=list)  # (x, y, z, qx, qy, qz, qw)


def load_reference(source: str | Path, name: str = "") -> ReferenceSet:
    """The reference set of a dataset bag (its /vpr/reference/image messages) or of an image folder
    (its images in name order). Raises TechniqueError saying what is wrong."""
    import cv2

    path = Path(source)
    if not str(source):
        raise TechniqueError("no reference set: set the `reference` parameter to a dataset bag or an image folder")
    if is_bag(path):
        return _from_bag(path, name)
    if not path.is_dir():
        raise TechniqueError(f"reference {path} is neither a dataset bag nor a folder of images")
    files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise TechniqueError(f"reference folder {path} holds no images ({', '.join(IMAGE_SUFFIXES)})")
    images = []
    for file in files:
        image = cv2.imread(str(file), cv2.IMREAD_COLOR)
        if image is None:
            raise TechniqueError(f"cannot read reference image {file}")
        images.append(image)
    return ReferenceSet(name or f"{path.parent.name}/{path.name}", images, [None] * len(images))


def _from_bag(path: Path, name: str) -> ReferenceSet:
    found: dict[int, tuple[np.ndarray, tuple[float, ...] | None]] = {}
    set_name = name
    try:
        for _, _, msg in read_messages(path, [REFERENCE_TOPIC]):
            img = msg.image
            if len(msg.compressed_image.data):
                image = decode_compressed(msg.compressed_image.format, msg.compressed_image.data)
            else:
                image = decode_image(img.encoding, img.height, img.width, img.step, img.data, img.is_bigendian)
            pose = None
            if msg.pose_valid:
                p, q = msg.pose.position, msg.pose.orientation
                pose = (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
            found[int(msg.reference_id)] = (image, pose)
            set_name = set_name or msg.reference_set
    except (BagError, ImageError) as error:
        raise TechniqueError(f"cannot load the reference set from {path}: {error}") from error
    if not found:
        raise TechniqueError(f"bag {path} has no reference images on {REFERENCE_TOPIC}; import the dataset with vpr-import")
    if sorted(found) != list(range(len(found))):
        raise TechniqueError(f"bag {path}: reference ids are not 0..{len(found) - 1}")
    return ReferenceSet(set_name, [found[i][0] for i in range(len(found))], [found[i][1] for i in range(len(found))])
