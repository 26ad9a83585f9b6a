# The posed example (bags/campus, made from route-campus, MIT licence): a later run's 36 query frames
# against the map of a mapping run, both imported with `vpr-import route` (see bags/README.md). hog and
# sad run live against the map bag; the voter reads the map's poses (its `reference` is the map) and
# publishes geometry_msgs/PoseWithCovarianceStamped in frame `map` on vpr/pose beside each PlaceMatch.
# Paths are relative to the working directory (the repository root, where `make demo` runs), else to
# this file's folder. Keys: vpr_voter/graph/config.py.
#   vpr-launch src/vpr_voter/launch/campus.yaml
bag: bags/campus/queries
map: bags/campus/map
rate: 10
techniques:
  - {technique: hog}
  - {technique: sad}
voter: {rule: borda, timeout: 2.0, ranking_size: 10, map_frame: map, min_confidence: 0.0, pose_candidates: 5,
        position_sigma_floor: 0.5, yaw_sigma_floor: 0.05}
drain: 3.0
