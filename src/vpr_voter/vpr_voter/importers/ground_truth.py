"""Ground truth from poses: the references that count as correct for a query are those within
`radius` metres of its pose (horizontal x-y distance, so GNSS altitude noise does not matter) and, when
`angle_deg` is given, whose heading (yaw) differs from the query's by at most that many degrees."""
from __future__ import annotations

from typing import Sequence

import numpy as np

from vpr_voter.stages.geometry import as_poses, wrap, yaw_of


class PlacesNear:
    """The map's posed references, asked for those near a pose."""

    def __init__(self, poses: Sequence[Sequence[float] | None], radius: float, angle_deg: float | None = None) -> None:
        if not radius > 0:
            raise ValueError(f"the ground-truth radius must be > 0 metres, got {radius}")
        if angle_deg is not None and not 0 < angle_deg <= 180:
            raise ValueError(f"the ground-truth angle must be in (0, 180] degrees, got {angle_deg}")
        self.ids = np.array([i for i, p in enumerate(poses) if p is not None], np.int64)
        self.poses = as_poses([poses[i] for i in self.ids]) if len(self.ids) else np.zeros((0, 7))
        self.yaws = yaw_of(self.poses[:, 3:]) if len(self.ids) else np.zeros(0)
        self.radius, self.angle = float(radius), None if angle_deg is None else np.radians(float(angle_deg))

    def correct_ids(self, pose: Sequence[float]) -> list[int]:
        """Reference ids near `pose` (x, y, z, qx, qy, qz, qw), ascending."""
        query = as_poses([pose])[0]
        near = np.hypot(self.poses[:, 0] - query[0], self.poses[:, 1] - query[1]) <= self.radius
        if self.angle is not None:
            near &= np.abs(wrap(self.yaws - yaw_of(query[3:])[0])) <= self.angle + 1e-12
        return [int(i) for i in self.ids[near]]

