"""`vpr-ballots DATASET_BAG OUT_BAG --techniques hog,cohog,sad [--param TECHNIQUE.NAME=VALUE ...] [--top-k 20]`

Runs image techniques in-process (no ROS graph) on a dataset bag's query images against its map,
or on a query bag's against `--map MAP_BAG`, and writes their ballots (vpr_msgs/Ballot on
/vpr/ballots, one per technique per query, the query's header stamp and frame, the technique's
mean compute time per query) with the ground truth into a new ballots bag: what the technique nodes
would publish. `vpr-evaluate OUT_BAG other_ballots_bag` combines them with precomputed ones.

Technique options: `--param alexnet.weights=alexnet.pt --param alexnet.device=cuda`, any parameter of
the registry (`vpr-technique --help` lists them). Reference descriptors come from the descriptor
cache (`--cache-dir`, default ~/.cache/vpr-ensemble/descriptors, the technique node's), so a second
run skips describing the map. One progress bar per technique, in queries per second. The bag is
written into a staging folder and renamed at the end: an error or Ctrl-C leaves nothing behind.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from vpr_msgs_py.ballot import BallotData
from vpr_msgs_py.bags import BagError, BagWriter, is_bag
from vpr_msgs_py.convert import ballot_to_bag
from vpr_msgs_py.dataset import BALLOT_TOPIC, GROUND_TRUTH_TOPIC
from vpr_msgs_py.stamps import stamp_to_ns
from vpr_voter.evaluation.ballots import BallotTable
from vpr_voter.evaluation.compute import check_techniques, compute_ballots, parse_params
from vpr_voter.evaluation.errors import EvaluationError
from vpr_voter.evaluation.inputs import BagInput, read_bag
from vpr_voter.importers import messages
from vpr_voter.importers.errors import DatasetImportError
from vpr_voter.importers.output import check_new_output, staged_bag

DEFAULT_K = 20


def frame_ids(bag: BagInput) -> dict[int, str]:
    """Per query stamp, its (first) image's frame id (no image decoded)."""
    frames: dict[int, str] = {}
    for _, _, msg in bag.images:
        frames.setdefault(stamp_to_ns(msg.header.stamp), msg.header.frame_id)
    return frames


def write_ballots_bag(out: Path, table: BallotTable, frame_ids: dict[int, str], indices: dict[int, int],
                      seconds: dict[str, float]) -> None:
    """The table's ballots, frame by frame (each technique's, then the ground truth), atomically."""
    with staged_bag(out) as target, BagWriter(target) as bag:
        for f, stamp in enumerate(int(s) for s in table.stamps):
            for n, technique in enumerate(table.techniques):
                keep = table.ids[f, n] >= 0
                ballot = BallotData(stamp, technique, table.reference_set, table.ids[f, n][keep],
                                    table.scores[f, n][keep], compute_time=seconds.get(technique, 0.0),
                                    reference_count=table.reference_count, frame_id=frame_ids.get(stamp, ""))
                bag.write(BALLOT_TOPIC, "vpr_msgs/msg/Ballot", ballot_to_bag(ballot, bag.store), stamp)
            if table.truth is not None:
                bag.write(GROUND_TRUTH_TOPIC, "vpr_msgs/msg/GroundTruth",
                          messages.ground_truth(bag.types, stamp, indices.get(stamp, f), table.reference_set,
                                                sorted(table.truth[f])), stamp)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vpr-ballots", description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("bag", type=Path, help="a dataset bag (map and queries), or a query bag with --map")
    p.add_argument("out", type=Path, help="the ballots bag to write (a new folder)")
    p.add_argument("--techniques", required=True, help="comma-separated, e.g. hog,cohog,sad,alexnet")
    p.add_argument("--param", action="append", default=[], metavar="TECHNIQUE.NAME=VALUE",
                   help="a technique's option, e.g. alexnet.weights=alexnet.pt (repeatable)")
    p.add_argument("--top-k", type=int, default=DEFAULT_K, help=f"ids per ballot (default {DEFAULT_K})")
    p.add_argument("--map", type=Path, default=None, help="map bag of a query bag's references")
    p.add_argument("--cache-dir", default="",
                   help="descriptor cache (default ~/.cache/vpr-ensemble/descriptors; 'none': no cache)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    return p


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Check the input, compute, write; returns what was written."""
    techniques = [t.strip() for t in args.techniques.split(",") if t.strip()]
    check_techniques(techniques)
    params = parse_params(args.param, techniques)
    if args.top_k < 1:
        raise EvaluationError(f"--top-k {args.top_k}: a ballot needs at least one id; choose K >= 1 (e.g. 20)")
    for path, what in ((args.bag, "the dataset bag"), (args.map, "--map")):
        if path is not None and not path.exists():
            raise EvaluationError(f"{what} {path} does not exist")
    check_new_output(args.out)
    source = read_bag(args.bag)
    reference = None if args.map is None else read_bag(args.map) if is_bag(args.map) else args.map  # or an image folder
    seconds: dict[str, float] = {}
    table = compute_ballots(source, techniques, args.top_k, progress=not args.quiet, strict=True, reference=reference,
                            params=params, cache_dir={"": None, "none": ""}.get(args.cache_dir, args.cache_dir),
                            timings=seconds)
    write_ballots_bag(args.out, table, frame_ids(source), source.query_indices, seconds)
    return {"queries": len(table.stamps), "techniques": table.techniques, "k": table.k, "seconds": seconds,
            "reference_set": table.reference_set}


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        written = run(args)
    except (EvaluationError, DatasetImportError, BagError) as error:
        print(f"vpr-ballots: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # e.g. the output's folder cannot be made
        print(f"vpr-ballots: cannot write {args.out}: {error.strerror or error} ({error.filename}); nothing was written",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"vpr-ballots: interrupted; {args.out} was not written", file=sys.stderr)
        return 130
    times = ", ".join(f"{t} {1 / s:.1f} queries/s" if s > 0 else t for t, s in written["seconds"].items())
    print(f"vpr-ballots: wrote {args.out} ({written['queries']} queries of {written['reference_set']}, top {written['k']} "
          f"of {', '.join(written['techniques'])}; {times})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
