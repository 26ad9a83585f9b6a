"""A rosbags typestore (ROS 2 Jazzy) with the vpr_msgs types registered from their .msg files.

The .msg files are the single source of truth: they are read from the installed
`share/vpr_msgs/msg` (ament index) or, in a source checkout, from `src/vpr_msgs_py/msg`.
"""
from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

from rosbags.typesys import Stores, get_typestore, get_types_from_msg
from rosbags.typesys.store import Typestore

PACKAGE = "vpr_msgs"
MSG_NAMES = ("Ballot", "PlaceMatch", "GroundTruth", "ReferenceImage")


def msg_dir() -> Path:
    """The folder holding vpr_msgs' .msg files."""
    source = Path(__file__).resolve().parent.parent / "msg"
    if source.is_dir():
        return source
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        installed = Path(prefix) / "share" / PACKAGE / "msg"
        if prefix and installed.is_dir():
            return installed
    raise FileNotFoundError(
        "cannot find the vpr_msgs .msg files: source the ROS workspace that holds vpr_msgs "
        "(AMENT_PREFIX_PATH) or run from a checkout of vpr-ensemble"
    )


@lru_cache(maxsize=1)
def vpr_typestore() -> Typestore:
    """The Jazzy typestore with vpr_msgs/msg/{Ballot, PlaceMatch, GroundTruth, ReferenceImage}."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name in MSG_NAMES:
        text = (msg_dir() / f"{name}.msg").read_text()
        types.update(get_types_from_msg(text, f"{PACKAGE}/msg/{name}"))
    store.register(types)
    return store
