"""Reference sets: the images of a reference map, from an image folder or a map (or dataset) bag.

`open_reference` reads a map lazily: its images are decoded when described (`LazyImages`, in chunks, in
order), and its `identity` is what the descriptor cache is keyed by without decoding any image: for a bag,
its resolved path, its files' names, sizes and mtimes and its count of reference messages (from the bag's
metadata); for a folder, its resolved path and its images' names, sizes and mtimes.
"""
from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from rosbags.rosbag2 import Reader

from vpr_msgs_py.bags import BagError, is_bag, read_messages
from vpr_msgs_py.dataset import REFERENCE_TOPIC, image_order
from vpr_msgs_py.dataset_bags import read_reference_map
from vpr_msgs_py.images import decode_compressed, decode_image
from vpr_msgs_py.typestore import vpr_typestore
from vpr_technique_nodes.technique import TechniqueError

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".ppm", ".pgm")


@dataclass
class ReferenceSet:
    """Images indexed by reference id (0..n-1), the set's name, and the places' poses when known."""

    name: str
    images: list[np.ndarray]
    poses: list[tuple[float, ...] | None] = field(default_factory=list)  # (x, y, z, qx, qy, qz, qw)
    identity: dict[str, Any] | None = None  # what the map's descriptor cache is keyed by (see the module)


def _files(paths: Sequence[str | Path]) -> list[list]:
    """[name, size, mtime_ns] of each file (os.stat on plain strings: a 100,000-image folder in under a second)."""
    return [[os.path.basename(f := os.fspath(p)), (st := os.stat(f)).st_size, st.st_mtime_ns] for p in paths]


class LazyImages(Sequence):
    """A map's images by reference id, decoded on access; a run of slices in order (as `fit` reads them)
    reads a bag once. `take(ids)` decodes only those."""

    def __init__(self, count: int, folder: Sequence[str | Path] | None = None, bag: Path | None = None) -> None:
        self.count, self.folder, self.bag = count, folder, bag
        self._stream: Any = None
        self._next = 0
        self._all: list[np.ndarray] | None = None

    def __len__(self) -> int:
        return self.count

    @property
    def sequential(self) -> bool:
        """Whether slices must be taken in order by one thread (a bag read in one pass)."""
        return self.bag is not None

    def _read(self, path: str | Path) -> np.ndarray:

        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise TechniqueError(f"cannot read reference image {path}")
        return image

    def _messages(self):
        for position, (_, _, msg) in enumerate(read_messages(self.bag, [REFERENCE_TOPIC])):
            if int(msg.reference_id) != position:  # not stored in id order: read the whole map once
                raise LookupError
            yield msg

    def _decode(self, msg: Any) -> np.ndarray:
        if len(msg.compressed_image.data):
            return decode_compressed(msg.compressed_image.format, msg.compressed_image.data)
        img = msg.image
        return decode_image(img.encoding, img.height, img.width, img.step, img.data, img.is_bigendian)

    def _whole(self) -> list[np.ndarray]:
        if self._all is None:
            self._all = load_reference(self.bag).images
        return self._all

    def take(self, ids: Sequence[int]) -> list[np.ndarray]:
        """The images of `ids`; ascending ids read a bag on from where the last read ended (one pass for a
        run of reads in order), else from its start."""
        ids = [int(i) for i in ids]
        if self.folder is not None:
            return [self._read(self.folder[i]) for i in ids]
        if self._all is not None or ids != sorted(ids):
            return [self._whole()[i] for i in ids]
        if not ids:
            return []
        if self._stream is None or ids[0] < self._next:
            self._stream, self._next = self._messages(), 0
        wanted, out = set(ids), {}
        try:
            while len(out) < len(wanted):
                msg = next(self._stream)
                if self._next in wanted:
                    out[self._next] = self._decode(msg)
                self._next += 1
        except LookupError:
            self._stream = None
            return [self._whole()[i] for i in ids]
        except StopIteration:
            self._stream = None
            raise TechniqueError(f"reference set {self.bag}: fewer reference images than its metadata counts "
                                 f"({self.count}); re-record or re-import the bag") from None
        except Exception as error:  # noqa: BLE001 - a bag damaged or changed since it was opened
            self._stream = None
            raise TechniqueError(f"cannot load the reference set from {self.bag}: {error}") from error
        return [out[i] for i in ids]

    def __getitem__(self, index):
        if isinstance(index, slice):
            return self.take(range(*index.indices(self.count)))
        if not -self.count <= index < self.count:
            raise IndexError(index)
        return self.take([index % self.count])[0]


def folder_images(path: Path) -> list[str]:
    """The image files of a reference folder, in natural order (as `vpr-import folder` numbers them).
    Raises TechniqueError when `path` is no folder or holds no image."""
    if not path.is_dir():
        raise TechniqueError(f"reference {path} is neither a dataset bag nor a folder of images")
    try:
        names, _ = image_order(p.name for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    except ValueError as error:
        raise TechniqueError(f"reference folder {path}: {error}") from error
    if not names:
        raise TechniqueError(f"reference folder {path} holds no images ({', '.join(IMAGE_SUFFIXES)})")
    return names


def open_reference(source: str | Path, name: str = "") -> ReferenceSet:
    """The reference set of `load_reference`, its images read lazily (`LazyImages`) and its `identity` taken
    from the files and the bag's metadata, so that a map whose descriptors are cached is never decoded."""
    path = Path(source)
    if not str(source):
        raise TechniqueError("no reference set: set the `reference` parameter to a map bag or an image folder")
    if is_bag(path):
        try:
            with Reader(path) as reader:
                maps = [c for c in reader.connections if c.topic == REFERENCE_TOPIC]
                count = sum(c.msgcount for c in maps)
                typed = all(c.msgtype == "vpr_msgs/msg/ReferenceImage" for c in maps)
                first = next(iter(reader.messages(connections=maps)), None) if maps and count and typed else None
        except Exception as error:  # noqa: BLE001 - rosbags raises several types for damaged bags
            raise TechniqueError(f"cannot load the reference set from {path}: {type(error).__name__}: "
                                 f"{error}") from error
        if first is None:
            return load_reference(path, name)  # no references, or of another type: the eager reader says so
        if not name:
            name = vpr_typestore().deserialize_cdr(first[2], first[0].msgtype).reference_set
        identity = {"bag": str(path.resolve()), "files": _files(sorted(p for p in path.iterdir() if p.is_file())),
                    "references": count}
        return ReferenceSet(name, LazyImages(count, bag=path), [None] * count, identity)
    names = folder_images(path)
    files = [os.path.join(path, n) for n in names]  # strings: Path objects cost seconds at 100,000 images
    identity = {"folder": str(path.resolve()), "files": _files(files)}
    return ReferenceSet(name or f"{path.parent.name}/{path.name}", LazyImages(len(files), folder=files),
                        [None] * len(files), identity)


def load_reference(source: str | Path, name: str = "") -> ReferenceSet:
    """The reference set of a map or dataset bag (its /vpr/reference/image messages, either layout of
    `vpr_msgs_py.dataset`) or of an image folder (its images in natural order, as `vpr-import folder`
    numbers them). Raises TechniqueError saying what is wrong."""

    path = Path(source)
    if not str(source):
        raise TechniqueError("no reference set: set the `reference` parameter to a map bag or an image folder")
    if is_bag(path):
        try:
            found = read_reference_map(path, name)
        except BagError as error:
            raise TechniqueError(f"cannot load the reference set from {path}: {error}") from error
        return ReferenceSet(found.reference_set, found.images, found.poses)
    names = folder_images(path)
    images = []
    for file_name in names:
        image = cv2.imread(str(path / file_name), cv2.IMREAD_COLOR)
        if image is None:
            raise TechniqueError(f"cannot read reference image {path / file_name}")
        images.append(image)
    return ReferenceSet(name or f"{path.parent.name}/{path.name}", images, [None] * len(images))
