"""Which bytes of a CDR (little-endian, XCDR1) message are alignment padding.

Fast CDR (rclpy) leaves padding bytes uninitialised while rosbags writes zeros, so two correct
serialisations of one message may differ there and only there.
"""
from __future__ import annotations

import struct

from rosbags.interfaces import Nodetype

SIZES = {"bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2, "int32": 4,
         "uint32": 4, "float32": 4, "int64": 8, "uint64": 8, "float64": 8}
HEADER = 4  # the encapsulation header; alignment counts from after it


def padding_mask(raw: bytes, msgtype: str, store) -> list[bool]:
    mask = [False] * len(raw)
    pos = HEADER

    def align(n: int) -> None:
        nonlocal pos
        while (pos - HEADER) % n:
            mask[pos] = True
            pos += 1

    def read_u32() -> int:
        nonlocal pos
        align(4)
        (value,) = struct.unpack_from("<I", raw, pos)
        pos += 4
        return value

    def walk(node) -> None:
        nonlocal pos
        kind, detail = node
        if kind == Nodetype.NAME:
            for _, sub in store.fielddefs[detail][1]:
                walk(sub)
        elif kind == Nodetype.BASE and detail[0] == "string":
            length = read_u32()  # includes the terminating NUL
            pos += length
        elif kind == Nodetype.BASE:
            size = SIZES[detail[0]]
            align(size)
            pos += size
        elif kind == Nodetype.SEQUENCE:
            for _ in range(read_u32()):
                walk(detail[0])
        else:  # fixed-size array
            for _ in range(detail[1]):
                walk(detail[0])

    walk((Nodetype.NAME, msgtype))
    return mask[:pos] + [True] * (len(raw) - pos)  # what follows the last field pads the message


def equal_but_padding(a: bytes, b: bytes, msgtype: str, store) -> bool:
    """True when a and b have the same length and agree on every byte that is not alignment padding."""
    if len(a) != len(b):
        return False
    mask = padding_mask(a, msgtype, store)
    return all(x == y or pad for x, y, pad in zip(a, b, mask))
