"""The offline evaluator behind `vpr-evaluate`: ballots from bags, the same rules and stages as the live voter
(batch API), metrics and the report; `selection` (`--select`, an ensemble chosen on a calibration split) and
`ballots_cli` (`vpr-ballots`: a dataset bag's ballots computed in-process, without a ROS graph)."""
