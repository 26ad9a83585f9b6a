"""sensor_msgs/Image and CompressedImage contents to and from numpy arrays (no ROS import).

Decoded images are uint8 BGR (H x W x 3) or gray (H x W), as OpenCV uses them, whatever the depth
of the input: 16-bit images keep their high byte, floating-point ones are scaled from their own
range (0..1 when they lie within it) to 0..255, and an alpha channel is dropped.

A damaged JPEG often decodes: libjpeg fills what it cannot read and only prints "Corrupt JPEG data"
on stderr. `jpeg_damage` says whether a JPEG's byte structure is broken, without decoding it.
"""
from __future__ import annotations

import re

import numpy as np

# encoding -> (channels, numpy dtype, channel order)
_LAYOUTS = {
    "mono8": (1, "u1", ""), "8UC1": (1, "u1", ""), "mono16": (1, "u2", ""), "16UC1": (1, "u2", ""),
    "32FC1": (1, "f4", ""), "rgb8": (3, "u1", "rgb"), "bgr8": (3, "u1", "bgr"), "8UC3": (3, "u1", "bgr"),
    "rgba8": (4, "u1", "rgb"), "bgra8": (4, "u1", "bgr"), "rgb16": (3, "u2", "rgb"), "bgr16": (3, "u2", "bgr"),
    "16UC3": (3, "u2", "bgr"), "rgba16": (4, "u2", "rgb"), "bgra16": (4, "u2", "bgr"),
}
ENCODINGS = tuple(_LAYOUTS)


def to_uint8(pixels: np.ndarray) -> np.ndarray:
    """The uint8 image of any-depth pixels: 16-bit -> high byte; float -> scaled (0..1 or its range)."""
    if pixels.dtype == np.uint8:
        return pixels
    if pixels.dtype.kind in "ui":
        shift = max(8 * pixels.dtype.itemsize - 8, 0)
        return (np.clip(pixels, 0, None).astype(np.uint64) >> shift).astype(np.uint8)
    values = np.nan_to_num(pixels.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    lo, hi = float(values.min(initial=0.0)), float(values.max(initial=0.0))
    if lo >= 0.0 and hi <= 1.0:
        return np.round(values * 255.0).astype(np.uint8)
    span = hi - lo if hi > lo else 1.0
    return np.round((values - lo) / span * 255.0).astype(np.uint8)


def to_bgr_or_gray(pixels: np.ndarray) -> np.ndarray:
    """uint8 BGR (3 channels) or gray (2-D) of decoded pixels with 1-4 channels (alpha dropped)."""
    pixels = to_uint8(pixels)
    if pixels.ndim == 3 and pixels.shape[2] == 1:
        return pixels[:, :, 0]
    if pixels.ndim == 3 and pixels.shape[2] == 2:  # gray + alpha
        return pixels[:, :, 0].copy()
    if pixels.ndim == 3 and pixels.shape[2] == 4:
        return pixels[:, :, :3].copy()
    return pixels


class ImageError(ValueError):
    """An image message that cannot be decoded; `kind` names the problem for rate-limited logging."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


def decode_image(encoding: str, height: int, width: int, step: int, data: bytes | np.ndarray,
                 is_bigendian: int = 0) -> np.ndarray:
    """The uint8 BGR or gray array of a sensor_msgs/Image's fields."""
    if encoding not in _LAYOUTS:
        raise ImageError("encoding", f"unsupported image encoding {encoding!r}; supported: {', '.join(ENCODINGS)}")
    if height == 0 or width == 0:
        raise ImageError("empty", f"empty image ({width} x {height})")
    buffer = np.frombuffer(bytes(data) if not isinstance(data, np.ndarray) else data.tobytes(), dtype=np.uint8)
    if len(buffer) != height * step:
        raise ImageError("size", f"image data has {len(buffer)} bytes, but height x step = {height} x {step} = {height * step}")
    channels, kind, order = _LAYOUTS[encoding]
    dtype = np.dtype(kind).newbyteorder(">" if is_bigendian else "<")
    row = width * channels * dtype.itemsize
    if step < row:
        raise ImageError("size", f"step {step} is shorter than a row of {width} {encoding} pixels ({row} bytes)")
    rows = np.ascontiguousarray(buffer.reshape(height, step)[:, :row])
    pixels = rows.view(dtype).reshape(height, width, channels) if channels > 1 else rows.view(dtype).reshape(height, width)
    if order == "rgb":
        pixels = np.concatenate([pixels[:, :, 2::-1], pixels[:, :, 3:]], axis=2)
    return np.ascontiguousarray(to_bgr_or_gray(pixels.astype(pixels.dtype.newbyteorder("="))))


def decode_compressed(format_: str, data: bytes | np.ndarray) -> np.ndarray:
    """The uint8 BGR (or gray) array of a sensor_msgs/CompressedImage (jpeg, png, ...)."""
    import cv2

    buffer = np.frombuffer(bytes(data) if not isinstance(data, np.ndarray) else data.tobytes(), dtype=np.uint8)
    if len(buffer) == 0:
        raise ImageError("empty", "empty compressed image")
    image = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ImageError("encoding", f"cannot decode compressed image of format {format_!r}")
    return np.ascontiguousarray(to_bgr_or_gray(image))


_RST0, _RST7, _SOI, _EOI, _SOS, _DRI, _TEM = 0xD0, 0xD7, 0xD8, 0xD9, 0xDA, 0xDD, 0x01
_SCAN_END = re.compile(rb"\xff[^\x00\xd0-\xd7]", re.DOTALL)  # 0xFF neither stuffed (0x00) nor a restart
_RESTART = re.compile(rb"\xff[\xd0-\xd7]")
_FRAMES = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}  # SOF0..SOF15 (0xC4 DHT, 0xC8 JPG, 0xCC DAC)


def jpeg_damage(data: bytes | np.ndarray) -> str:
    """Why a JPEG's byte structure breaks ITU-T T.81 (Annex B), or "" when it holds, or when `data` is not a
    JPEG (it does not begin with the SOI marker 0xFFD8, so a decoder does not take it for one).

    Checked, without decoding: marker segments whose lengths stay within the data; a frame header (SOF)
    before the first scan; in each scan's entropy-coded data, every 0xFF followed by 0x00 (stuffing) or,
    with a restart interval, by the next restart marker RST0..RST7 in turn, or else by the marker that
    ends the scan; an EOI marker after the last scan (what follows it is not the image's, unless it holds
    no SOI of an appended image and ends with a second EOI: then the first one lay inside the image). Each
    such break is one libjpeg warns about ("Corrupt JPEG data: ...", "Premature end of JPEG file") while
    still returning a picture. Damage that leaves the structure whole (bad bytes without an 0xFF among
    them, or a lucky stuffed 0xFF00) is not seen: that needs a full decode.
    """
    raw = data.tobytes() if isinstance(data, np.ndarray) else bytes(data)
    n = len(raw)
    if n < 2 or raw[0] != 0xFF or raw[1] != _SOI:
        return ""
    truncated = f"no EOI marker: the data ends at byte {n} (truncated)"
    pos, frame, interval = 2, False, 0
    while True:
        if pos >= n:
            return truncated
        if raw[pos] != 0xFF:
            return f"byte {pos} of {n}: 0x{raw[pos]:02X} where a marker must begin"
        while pos < n and raw[pos] == 0xFF:  # fill bytes may precede a marker
            pos += 1
        if pos >= n:
            return truncated
        marker, at = raw[pos], pos - 1
        pos += 1
        if marker == _EOI:
            if not frame:
                return f"byte {at} of {n}: EOI before any frame header"
            rest = raw[pos:]  # an appended image (MPF) begins with SOI; the image's own EOI ends it
            if rest.endswith(b"\xff\xd9") and b"\xff\xd8" not in rest:
                return f"byte {at} of {n}: an EOI marker inside the image (the data ends with another)"
            return ""
        if marker == _TEM:
            continue
        if marker < 0xC0 or marker == _SOI or _RST0 <= marker <= _RST7:
            return f"byte {at} of {n}: marker 0xFF{marker:02X} is not allowed here"
        if pos + 2 > n:
            return truncated
        length = raw[pos] << 8 | raw[pos + 1]
        if length < 2 or pos + length > n:
            return f"byte {at} of {n}: the 0xFF{marker:02X} segment of {length} bytes runs past the end of the data"
        if marker == _DRI and length >= 4:
            interval = raw[pos + 2] << 8 | raw[pos + 3]
        frame = frame or marker in _FRAMES
        pos += length
        if marker != _SOS:
            continue
        if not frame:
            return f"byte {at} of {n}: a scan (SOS) before any frame header (SOF)"
        scan_end = _SCAN_END.search(raw, pos)  # the marker that ends the entropy-coded data
        if scan_end is None:
            return truncated
        for turn, restart in enumerate(_RESTART.finditer(raw, pos, scan_end.start())):
            code = raw[restart.start() + 1]
            if not interval or code != _RST0 + turn % 8:
                return (f"byte {restart.start()} of {n}: restart marker 0xFF{code:02X} "
                        + (f"where RST{turn % 8} is due" if interval else "in a JPEG without a restart interval"))
        pos = scan_end.start()


def encode_rgb8(image_bgr: np.ndarray) -> tuple[str, int, int, int, np.ndarray]:
    """(encoding, height, width, step, data) of a BGR or gray uint8 image, as rgb8 or mono8."""
    if image_bgr.ndim == 2:
        h, w = image_bgr.shape
        return "mono8", h, w, w, np.ascontiguousarray(image_bgr).reshape(-1)
    h, w, _ = image_bgr.shape
    return "rgb8", h, w, 3 * w, np.ascontiguousarray(image_bgr[:, :, ::-1]).reshape(-1)
