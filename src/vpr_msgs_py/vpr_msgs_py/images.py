"""sensor_msgs/Image and CompressedImage contents to and from numpy arrays (no ROS import).

Decoded images are uint8 BGR (H x W x 3) or gray (H x W), as OpenCV uses them.
"""
from __future__ import annotations

import numpy as np

ENCODINGS = ("mono8", "mono16", "rgb8", "bgr8", "rgba8", "bgra8")
_CHANNELS = {"mono8": 1, "mono16": 1, "rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4}


class ImageError(ValueError):
    """An image message that cannot be decoded; `kind` names the problem for rate-limited logging."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


def decode_image(encoding: str, height: int, width: int, step: int, data: bytes | np.ndarray,
                 is_bigendian: int = 0) -> np.ndarray:
    """The uint8 BGR or gray array of a sensor_msgs/Image's fields."""
    if encoding not in _CHANNELS:
        raise ImageError("encoding", f"unsupported image encoding {encoding!r}; supported: {', '.join(ENCODINGS)}")
    if height == 0 or width == 0:
        raise ImageError("empty", f"empty image ({width} x {height})")
    buffer = np.frombuffer(bytes(data) if not isinstance(data, np.ndarray) else data.tobytes(), dtype=np.uint8)
    if len(buffer) != height * step:
        raise ImageError("size", f"image data has {len(buffer)} bytes, but height x step = {height} x {step} = {height * step}")
    channels = _CHANNELS[encoding]
    depth = 2 if encoding == "mono16" else 1
    if step < width * channels * depth:
        raise ImageError("size", f"step {step} is shorter than a row of {width} {encoding} pixels ({width * channels * depth} bytes)")
    rows = buffer.reshape(height, step)[:, : width * channels * depth]
    if encoding == "mono16":
        values = rows.view(">u2" if is_bigendian else "<u2").reshape(height, width)
        return (values >> 8).astype(np.uint8)
    pixels = rows.reshape(height, width, channels) if channels > 1 else rows.reshape(height, width)
    if encoding == "rgb8":
        return pixels[:, :, ::-1].copy()
    if encoding == "rgba8":
        return pixels[:, :, 2::-1].copy()
    if encoding == "bgra8":
        return pixels[:, :, :3].copy()
    return pixels.copy()


def decode_compressed(format_: str, data: bytes | np.ndarray) -> np.ndarray:
    """The uint8 BGR (or gray) array of a sensor_msgs/CompressedImage (jpeg, png, ...)."""
    import cv2

    buffer = np.frombuffer(bytes(data) if not isinstance(data, np.ndarray) else data.tobytes(), dtype=np.uint8)
    if len(buffer) == 0:
        raise ImageError("empty", "empty compressed image")
    image = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ImageError("encoding", f"cannot decode compressed image of format {format_!r}")
    if image.ndim == 3 and image.shape[2] == 4:
        image = image[:, :, :3]
    return image


def encode_rgb8(image_bgr: np.ndarray) -> tuple[str, int, int, int, np.ndarray]:
    """(encoding, height, width, step, data) of a BGR or gray uint8 image, as rgb8 or mono8."""
    if image_bgr.ndim == 2:
        h, w = image_bgr.shape
        return "mono8", h, w, w, np.ascontiguousarray(image_bgr).reshape(-1)
    h, w, _ = image_bgr.shape
    return "rgb8", h, w, 3 * w, np.ascontiguousarray(image_bgr[:, :, ::-1]).reshape(-1)
