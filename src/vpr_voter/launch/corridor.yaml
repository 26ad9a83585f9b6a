# The live graph on the bundled Corridor bag: two image techniques computed live (hog, sad) and the
# paper's eight techniques replayed from their recorded top-20 ballots. Paths are relative to the
# repository root (where `make demo` runs).
bag: bags/corridor
rate: 10
techniques:
  - {technique: hog, reference: bags/corridor}
  - {technique: sad, reference: bags/corridor}
  - {technique: precomputed, label: AMOSNet, matrix_path: bags/corridor_ballots, reference_set: corridor/ref}
  - {technique: precomputed, label: HOG, matrix_path: bags/corridor_ballots, reference_set: corridor/ref}
  - {technique: precomputed, label: AlexNet_VPR, matrix_path: bags/corridor_ballots, reference_set: corridor/ref}
  - {technique: precomputed, label: HybridNet, matrix_path: bags/corridor_ballots, reference_set: corridor/ref}
  - {technique: precomputed, label: NetVLAD, matrix_path: bags/corridor_ballots, reference_set: corridor/ref}
  - {technique: precomputed, label: RegionVLAD, matrix_path: bags/corridor_ballots, reference_set: corridor/ref}
  - {technique: precomputed, label: CoHOG, matrix_path: bags/corridor_ballots, reference_set: corridor/ref}
  - {technique: precomputed, label: CALC, matrix_path: bags/corridor_ballots, reference_set: corridor/ref}
voter: {rule: condorcet, timeout: 2.0, top_k: 10}
drain: 4.0
