"""The voting core: one frame's ballots (`profile`) decided by a rule (`rules`, compiled with numba by
`compiled`), one frame at a time or in batches (`vote`), with per-technique weights. No ROS import."""
