#!/usr/bin/env python3
"""Make the bundled posed example, bags/campus/{map,queries}, from ../shared/data/route-campus (MIT).

    .venv/bin/python tools/make_campus_bags.py [--out bags/campus]

Two synthetic robot runs along the campus loop are recorded with rosbags (tests/helpers/robot_bag.py),
then imported exactly as a user's own bags would be:
- run 1, the mapping run: the 72 images, one per second (JPEG), odometry (nav_msgs/Odometry) at 20 Hz;
    vpr-import route RUN1 bags/campus/map --images /camera/image/compressed --poses /odom --name campus
- run 2, a later visit of every second place, 0.8 m to the side: darker, 4 px shifted, with sensor noise,
  localised poses (geometry_msgs/PoseWithCovarianceStamped) at 10 Hz;
    vpr-import route RUN2 bags/campus/queries --images /camera/image/compressed --poses /amcl_pose \\
        --map bags/campus/map --gt-radius 5
The route's MIT LICENSE is copied beside the bags.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))

from helpers.robot_bag import CAMPUS, campus_run  # noqa: E402

from vpr_voter.importers.cli import main as import_main  # noqa: E402

IMAGES = "/camera/image/compressed"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "bags" / "campus")
    args = parser.parse_args(argv)
    if not CAMPUS.is_dir():  # the tests' stand-in made from bags/campus/map would make the bags from themselves
        print(f"{CAMPUS} is missing: the bags are made from ../shared/data/route-campus (VPR_SHARED names another "
              "shared folder)", file=sys.stderr)
        return 1
    if args.out.exists():
        print(f"{args.out} exists already; remove it to make the bags again", file=sys.stderr)
        return 1
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        campus_run(image_topic=IMAGES, jpeg_quality=85).write(scratch / "run1")
        campus_run(range(0, 72, 2), second_visit=True, offset=(0.8, -0.4), pose_type="posecov", pose_topic="/amcl_pose",
                   pose_rate=10.0, image_topic=IMAGES, jpeg_quality=85,
                   start_ns=1_700_000_600 * 1_000_000_000).write(scratch / "run2")
        args.out.mkdir(parents=True)
        if import_main(["route", str(scratch / "run1"), str(args.out / "map"), "--images", IMAGES, "--poses", "/odom",
                        "--name", "campus"]):
            return 1
        if import_main(["route", str(scratch / "run2"), str(args.out / "queries"), "--images", IMAGES, "--poses",
                        "/amcl_pose", "--map", str(args.out / "map"), "--gt-radius", "5"]):
            return 1
    shutil.copyfile(CAMPUS / "LICENSE", args.out / "LICENSE")
    return 0


if __name__ == "__main__":
    sys.exit(main())
