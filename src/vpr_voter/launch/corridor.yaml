# The live graph on the bundled Corridor bag: two image techniques computed live (hog, sad) and the
# paper's eight techniques replayed from their recorded top-20 ballots. Paths are relative to the
# repository root (where `make demo` runs). The player is reliable, so the techniques subscribe reliably
# (image_qos) and no replayed frame is lost.
bag: bags/corridor
rate: 10
techniques:
  - {technique: hog, reference: bags/corridor, image_qos: reliable}
  - {technique: sad, reference: bags/corridor, image_qos: reliable}
  - {technique: precomputed, label: AMOSNet, matrix_path: bags/corridor_ballots, reference_set: corridor/ref, image_qos: reliable}
  - {technique: precomputed, label: HOG, matrix_path: bags/corridor_ballots, reference_set: corridor/ref, image_qos: reliable}
  - {technique: precomputed, label: AlexNet_VPR, matrix_path: bags/corridor_ballots, reference_set: corridor/ref, image_qos: reliable}
  - {technique: precomputed, label: HybridNet, matrix_path: bags/corridor_ballots, reference_set: corridor/ref, image_qos: reliable}
  - {technique: precomputed, label: NetVLAD, matrix_path: bags/corridor_ballots, reference_set: corridor/ref, image_qos: reliable}
  - {technique: precomputed, label: RegionVLAD, matrix_path: bags/corridor_ballots, reference_set: corridor/ref, image_qos: reliable}
  - {technique: precomputed, label: CoHOG, matrix_path: bags/corridor_ballots, reference_set: corridor/ref, image_qos: reliable}
  - {technique: precomputed, label: CALC, matrix_path: bags/corridor_ballots, reference_set: corridor/ref, image_qos: reliable}
voter: {rule: condorcet, timeout: 2.0, top_k: 10}
drain: 4.0
