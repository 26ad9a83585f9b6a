# The live graph on the bundled Corridor bag: two image techniques computed live (hog, sad) on the bag's
# reference map and the paper's eight techniques replayed from their recorded top-20 ballots, labelled
# with the map's reference set (read from the bag). Paths are relative to the working directory (the
# repository root, where `make demo` runs), else to this file's folder. Keys: vpr_voter/graph/config.py.
#   vpr-launch src/vpr_voter/launch/corridor.yaml [--namespace /robot1] [--player ros2bag]
#   ros2 launch vpr_voter ensemble.launch.py bag:=BAG ballots:=BALLOTS [namespace:=/robot1] [player:=ros2bag]
bag: bags/corridor
ballots: bags/corridor_ballots
player: vpr-play         # or ros2bag: no player node, the techniques take the bag's compressed queries
rate: 10
techniques:              # image_qos is reliable (both players are): no frame is lost
  - {technique: hog}
  - {technique: sad}
  - {technique: precomputed, label: AMOSNet}
  - {technique: precomputed, label: HOG}
  - {technique: precomputed, label: AlexNet_VPR}
  - {technique: precomputed, label: HybridNet}
  - {technique: precomputed, label: NetVLAD}
  - {technique: precomputed, label: RegionVLAD}
  - {technique: precomputed, label: CoHOG}
  - {technique: precomputed, label: CALC}
voter: {rule: condorcet, timeout: 2.0, ranking_size: 10}   # votes at K = 20, the ballots' length (as vpr-evaluate --top-k 20); ballot_depth: K votes at K
drain: 4.0
