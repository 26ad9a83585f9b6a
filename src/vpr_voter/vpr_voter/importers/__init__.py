"""Importers behind `vpr-import` (`cli`): datasets, robot bags and image folders into the bags of `vpr_msgs_py.dataset`.

- `vprbench`: a VPR-Bench folder -> dataset bag; VPR-Bench precomputed matrices -> ballots bag,
- `route`: a robot's rosbag (images + poses) -> map bag, or query bag with ground truth from poses,
- `folder`: a folder of images (+ a CSV of poses) -> map bag, or query bag as route makes,
- `queries`: the query bags of both (images, poses, ground truth from poses),
- `robot_bag`: reading any rosbag2 / ROS 1 bag's image and pose topics (rosbags, no ROS),
- `poses`, `ground_truth`: the pure parts (interpolation, local ENU frame, keyframes; places within R m),
- `files`, `messages`, `output`: image files in natural order, message builders, atomic output folders.
Every importer checks its whole input before the output appears, and writes nothing on error.
"""
from vpr_voter.importers.errors import DatasetImportError, ImportSummary

__all__ = ["DatasetImportError", "ImportSummary"]
