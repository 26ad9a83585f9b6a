"""A chosen ensemble: search technique subsets x rules x K (x weights) x sequence stage on a calibration split, and
report the choice on the held-out split beside the best single technique, the paper's rules over
every technique, and the oracle bound; write the choice as the voter's ROS 2 parameters file.

The search decides every candidate configuration with the batch API, one `vote_batch` call per
(rule, K) over all subsets at once: a technique outside a subset casts an empty ballot (an
abstention), which decides each frame exactly as leaving the technique out does (tested). A sequence
stage (`stages`: `SequenceSettings`, one per stage tried; none by default) runs after the rule over
the whole stream of every frame (causal, as live; it sees the other split's ballots, never their
truth), each subset's stream on its own (`sequence_batch`'s resets), and is scored on the
calibration frames like the rule's decisions.

The choice, made for small calibration splits, where the configuration with the most correct
decisions among thousands is mostly the luckiest (the winner's curse):
1. Each configuration is scored by cross-validation over `folds` contiguous blocks of the
   calibration frames (blocks, not interleaved frames: neighbouring frames of a sequence look alike).
   Unweighted configurations learn nothing, so their score is their accuracy on the calibration
   split; weighted ones are scored on each block with weights learned on the other blocks.
2. The top configuration: the highest score; ties go to the larger sum of reciprocal ranks
   (1 / (1 + place of the first correct id among the fused ranking's first 10), 0 without one: the
   ranking's information beyond its first id), then to fewer techniques, then to no stage before a
   stage (stages in the order given), then to the rule listed first, then to the smaller K, then to
   unweighted.
3. Noise: one standard error of the top configuration's score, from its accuracy on each block
   (std / sqrt(folds)). Every configuration within it of the top's score is as good as the data
   can tell (the one-standard-error rule of Breiman et al., "Classification and Regression Trees").
4. Among those, the simplest is chosen: a baseline first, i.e. a single technique or a rule over
   all techniques (no subset chosen: the least room to fit noise), without a sequence stage before
   with one, then the highest score (ties as in 2); else the subset with the fewest techniques,
   without a stage before with one, then the highest score (ties as in 2). A stage (path or hmm, with
   the settings given, not tuned) counts as one choice more than none: it is simpler than a larger
   subset and not as simple as no stage.
The choice therefore never scores below the best single technique or any rule over all techniques
(frame by frame) on the calibration split. Weights, when searched, are each technique's top-1 accuracy on the
frames they are learned from, scaled to mean 1 (as --calibrate's).
"""
from __future__ import annotations

import dataclasses
import itertools
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple, Sequence

import numpy as np
import yaml

from vpr_voter.stages.sequence import SequenceSettings, sequence_batch
from vpr_voter.voting.profile import parse_tie_break
from vpr_voter.voting.result import NO_DECISION
from vpr_voter.voting.vote import vote_batch

MAX_TECHNIQUES = 16  # 65,535 subsets; beyond that the search is refused
RECIPROCAL_DEPTH = 10  # the fused ranking's ids that the tie-break's reciprocal rank looks at
FOLDS = 5  # contiguous blocks of the calibration split for the cross-validated scores and their noise


class SelectionError(ValueError):
    """A search that cannot run as asked; the message says what to change."""


@dataclass(frozen=True)
class Configuration:
    techniques: tuple[str, ...]
    rule: str
    k: int
    weights: tuple[float, ...] = ()  # one per technique, () for unweighted
    stage: SequenceSettings = field(default_factory=SequenceSettings)  # the sequence stage after the rule

    def label(self) -> str:
        w = f", weights {', '.join(f'{t}={x:.3g}' for t, x in zip(self.techniques, self.weights))}" if self.weights else ""
        return f"{self.rule}, K = {self.k}, {'+'.join(self.techniques)}{w}" + (f", + {self.stage.sequence}"
                                                                                 if self.stage.enabled else "")

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"techniques": list(self.techniques), "rule": self.rule, "k": self.k,
                               "sequence": self.stage.sequence}
        if self.stage.enabled:
            out["sequence_settings"] = dataclasses.asdict(self.stage)
        if self.weights:
            out["weights"] = {t: round(w, 6) for t, w in zip(self.techniques, self.weights)}
        return out


@dataclass
class Selection:
    """The search's outcome: scores on the calibration split (`learn_*`, cross-validated) and
    accuracies on the held-out one; `best` is the choice, `top` the highest-scoring configuration."""

    best: Configuration
    learn_accuracy: float
    held_out_accuracy: float
    best_single: tuple[str, float]  # the technique with the best held-out top-1 accuracy
    paper_rules: dict[str, float]  # held-out accuracy of each rule over all techniques at best.k
    oracle: float  # held-out share of frames where some technique's top-1 is correct
    searched: int  # configurations tried
    seconds: float
    runners_up: list[tuple[Configuration, float, float]] = field(default_factory=list)  # (config, learn, held)
    top: Configuration | None = None  # the highest score on the calibration split
    top_learn_accuracy: float = 0.0
    top_held_out_accuracy: float = 0.0
    noise: float = 0.0  # one standard error of the top's score (from its accuracy on each block)
    within_noise: int = 0  # configurations within `noise` of the top's score
    folds: int = 0
    learn_best_single: tuple[str, float] = ("", 0.0)  # the single technique scoring highest on the calibration split
    tie_break: tuple[str, ...] = ()  # the chain every configuration was decided with (parse_tie_break's)

    @property
    def share_of_gap(self) -> float:
        """(selected - best single) / (oracle - best single) on the held-out split (1 when no gap)."""
        gap = self.oracle - self.best_single[1]
        return (self.held_out_accuracy - self.best_single[1]) / gap if gap > 0 else 1.0

    def to_json(self, digits: int = 6) -> dict[str, Any]:
        r = lambda x: round(float(x), digits)  # noqa: E731
        return {"best": self.best.to_json(), "learn_accuracy": r(self.learn_accuracy),
                "held_out_accuracy": r(self.held_out_accuracy),
                "best_single": {"name": self.best_single[0], "accuracy": r(self.best_single[1])},
                "paper_rules": {k: r(v) for k, v in self.paper_rules.items()}, "oracle": r(self.oracle),
                "share_of_gap": r(self.share_of_gap), "searched": self.searched,
                "top": None if self.top is None else dict(self.top.to_json(), learn_accuracy=r(self.top_learn_accuracy),
                                                          held_out_accuracy=r(self.top_held_out_accuracy)),
                "noise": r(self.noise), "within_noise": self.within_noise, "folds": self.folds,
                "learn_best_single": {"name": self.learn_best_single[0], "accuracy": r(self.learn_best_single[1])},
                "runners_up": [dict(c.to_json(), learn_accuracy=r(a), held_out_accuracy=r(b))
                               for c, a, b in self.runners_up]}


def truth_keys(truth: Sequence[set[int]], frames: np.ndarray, places: int) -> np.ndarray:
    """Sorted keys f * places + id of the correct ids of `frames` (row f of the frames' order)."""
    keys = [f * places + i for f, frame in enumerate(frames) for i in truth[frame] if 0 <= i < places]
    return np.unique(np.array(keys, dtype=np.int64))


def correct_of(winners: np.ndarray, keys: np.ndarray, places: int, period: int = 0) -> np.ndarray:
    """(F,) bool: winners[f] is a correct id of frame f (keys from `truth_keys`); with `period`, frame
    f is frame f % period of the keys (the search's subsets, one after another)."""
    f = np.arange(len(winners), dtype=np.int64)
    if period:
        f %= period
    return (winners != NO_DECISION) & _member(f * places + winners, keys)


def _member(values: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """values in the sorted `keys`, by binary search."""
    if not len(keys):
        return np.zeros(values.shape, bool)
    at = np.minimum(np.searchsorted(keys, values), len(keys) - 1)
    return keys[at] == values


def reciprocal_ranks(ranking: np.ndarray, keys: np.ndarray, places: int, period: int = 0,
                     depth: int = RECIPROCAL_DEPTH) -> np.ndarray:
    """(F,) 1 / (1 + place of the first correct id) in each fused ranking's first `depth` ids, 0 when
    none is correct (frames as in `correct_of`)."""
    top = ranking[:, :depth]
    f = np.arange(len(top), dtype=np.int64)
    if period:
        f %= period
    hit = (top != NO_DECISION) & _member(f[:, None] * places + top, keys)
    first = np.argmax(hit, axis=1)
    return np.where(hit.any(axis=1), 1.0 / (1.0 + first), 0.0)


def technique_weights(top1_correct: np.ndarray) -> np.ndarray:
    """(N,) weights: each technique's top-1 accuracy over the mean accuracy (1s when all are wrong)."""
    accuracy = top1_correct.mean(axis=0)
    return accuracy / accuracy.mean() if accuracy.mean() > 0 else np.ones_like(accuracy)


def fold_blocks(frames: int, folds: int = FOLDS) -> np.ndarray:
    """(frames,) int: the block (0..folds-1) of each calibration frame, in order, as even as can be;
    fewer blocks when there are fewer frames."""
    folds = max(1, min(int(folds), frames))
    block = np.empty(frames, np.int64)
    for b, part in enumerate(np.array_split(np.arange(frames), folds)):
        block[part] = b
    return block


def cross_validated_weights(top1_correct: np.ndarray, block: np.ndarray) -> np.ndarray:
    """(F, N) weights of each calibration frame's voters: `technique_weights` of the frames of the
    other blocks (of every frame when there is one block)."""
    blocks = int(block.max()) + 1
    per_block = np.stack([technique_weights(top1_correct[block != b] if blocks > 1 else top1_correct)
                          for b in range(blocks)])
    return per_block[block]


def standard_error(per_block: np.ndarray) -> float:
    """One standard error of a mean over blocks: std (ddof 1) / sqrt(blocks); 0 for one block."""
    return float(per_block.std(ddof=1) / np.sqrt(len(per_block))) if len(per_block) > 1 else 0.0


class Scored(NamedTuple):
    """A configuration's place in the search's order (ascending, best first: the module's step 2), and
    the indices that name it."""

    minus_correct: int  # -(correct decisions on the calibration frames)
    minus_reciprocal: float  # -(sum of reciprocal ranks there), rounded to 1e-9
    size: int  # techniques in the subset
    stage: int  # index into the search's stages
    rule: int  # index into the search's rules
    k: int
    weighted: int  # 0: unweighted; 1: accuracy weights
    subset: int  # index into the search's subsets


@dataclass(frozen=True, eq=False)
class SearchSpace:
    """The configurations searched (subsets x rules x K x weights x stages) and what scores them on the
    calibration frames (`learn`)."""

    ids: np.ndarray  # (F, N, K) ballots of every frame
    scores: np.ndarray  # (F, N, K)
    techniques: tuple[str, ...]
    rules: tuple[str, ...]
    ks: tuple[int, ...]
    stages: tuple[SequenceSettings, ...]
    tie_break: str | None
    learn: np.ndarray  # the calibration frames, in their order
    places: int  # above every id and correct id (the truth keys' stride)
    stage_places: int  # the places the stages run over
    subsets: list[tuple[int, ...]]  # the technique indices of each subset
    mask: np.ndarray  # (S, N) bool: the techniques of each subset
    learn_keys: np.ndarray  # `truth_keys` of the calibration frames
    top1_learn: np.ndarray  # (len(learn), N) bool: each technique's top-1 is correct
    block: np.ndarray  # (len(learn),) the block of each calibration frame (`fold_blocks`)
    weight_options: list[np.ndarray | None]  # None (unweighted), then, when weighted, (len(learn), N) weights
    every_weights: list[np.ndarray | None]  # the same for every frame (a stage's whole stream)

    @property
    def blocks(self) -> int:
        return int(self.block.max()) + 1

    def voted_frames(self, stage: SequenceSettings) -> np.ndarray:
        """The frames a configuration votes on: the calibration frames, or every frame for a stage."""
        return self.learn if not stage.enabled else np.arange(len(self.ids))


def check_search(ids: np.ndarray, techniques: Sequence[str], learn: np.ndarray, held: np.ndarray, ks: Sequence[int],
                 folds: int) -> None:
    """SelectionError when the search cannot run as asked."""
    n = len(techniques)
    if n == 0 or not len(learn) or not len(held):
        raise SelectionError("--select needs techniques and frames on both splits")
    if n > MAX_TECHNIQUES:
        raise SelectionError(f"--select searches 2^N - 1 subsets: {n} techniques are too many (at most "
                             f"{MAX_TECHNIQUES}); name fewer with --techniques")
    if max(ks) > ids.shape[2]:
        raise SelectionError(f"K = {max(ks)} is beyond the ballots' {ids.shape[2]} ids")
    if folds < 1:
        raise SelectionError(f"folds must be >= 1, got {folds}")


def search_space(ids: np.ndarray, scores: np.ndarray, truth: Sequence[set[int]], techniques: Sequence[str],
                 learn: np.ndarray, rules: Sequence[str], ks: Sequence[int], weighted: bool, tie_break: str | None,
                 max_size: int, folds: int, stages: Sequence[SequenceSettings],
                 reference_count: int) -> SearchSpace:
    """`select_ensemble`'s configurations and the calibration frames' truth, blocks and weights: a
    calibration frame's weights are learned on the other blocks; every other frame's (a stage's
    stream) on every calibration frame."""
    n, frames = len(techniques), len(ids)
    learn = np.asarray(learn)
    places = int(max(ids.max(initial=0), max((max(t) for t in truth if t), default=0))) + 1
    subsets = [s for size in range(1, (max_size or n) + 1) for s in itertools.combinations(range(n), size)]
    mask = np.zeros((len(subsets), n), bool)
    for s, subset in enumerate(subsets):
        mask[s, list(subset)] = True
    learn_keys = truth_keys(truth, learn, places)
    top1_learn = correct_of_matrix(ids[learn, :, 0], learn_keys, places)
    block = fold_blocks(len(learn), folds)
    weight_options: list[np.ndarray | None] = [None]
    if weighted:
        weight_options.append(cross_validated_weights(top1_learn, block))
    every_weights = [None if w is None else np.tile(technique_weights(top1_learn), (frames, 1)) for w in weight_options]
    for w, every in zip(weight_options, every_weights):
        if w is not None:
            every[learn] = w
    return SearchSpace(ids, scores, tuple(techniques), tuple(rules), tuple(int(k) for k in ks),
                       tuple(stages) or (SequenceSettings(),), tie_break, learn, places,
                       max(int(reference_count), int(ids.max(initial=0)) + 1), subsets, mask, learn_keys, top1_learn,
                       block, weight_options, every_weights)


def subset_ballots(space: SearchSpace, subset_mask: np.ndarray, k: int,
                   on: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(S * len(on), N, k) ids and scores of the frames `on` for each subset of `subset_mask` (S, N): the
    others abstain."""
    count, n = subset_mask.shape
    ids, scores = space.ids[on][None, :, :, :k], space.scores[on][None, :, :, :k]
    return (np.where(subset_mask[:, None, :, None], ids, NO_DECISION).reshape(-1, n, k),
            np.broadcast_to(scores, (count, len(on), n, k)).reshape(-1, n, k))


def decide(space: SearchSpace, stage: SequenceSettings, rule: str, k: int, subset_mask: np.ndarray, weighted: int,
           ballots: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(S, len(learn)) winners and (S, len(learn), C) rankings of the subsets of `subset_mask` (S, N) on the
    calibration frames: the rule's over those frames, or the stage's after the rule over every frame.
    `ballots`: their `subset_ballots`, when made already."""
    count, frames, learn = len(subset_mask), len(space.ids), space.learn
    sub_ids, sub_scores = ballots if ballots is not None else subset_ballots(space, subset_mask, k,
                                                                             space.voted_frames(stage))
    w = (space.weight_options if not stage.enabled else space.every_weights)[weighted]
    result = vote_batch(rule, sub_ids, sub_scores, weights=None if w is None else np.tile(w, (count, 1)),
                        tie_break=space.tie_break)
    if not stage.enabled:
        return result.winners.reshape(count, len(learn)), result.ranking.reshape(count, len(learn), -1)
    staged = sequence_batch(stage, result.ranking, result.scores, places=space.stage_places,
                            starts=np.arange(count) * frames)
    return staged.winners.reshape(count, frames)[:, learn], staged.ranking.reshape(count, frames, -1)[:, learn]


def score_configurations(space: SearchSpace) -> list[Scored]:
    """Every configuration's `Scored` on the calibration frames, best first (the module's steps 1-2); one
    `vote_batch` call per (K, stage, weights, rule) over every subset at once."""
    count, learn = len(space.subsets), len(space.learn)
    scored: list[Scored] = []
    ballots: dict[tuple[bool, int], tuple[np.ndarray, np.ndarray]] = {}  # the subsets' ballots of one K and stream
    for k in space.ks:
        for g, stage in enumerate(space.stages):
            if (stage.enabled, k) not in ballots:
                ballots.clear()
                ballots[stage.enabled, k] = subset_ballots(space, space.mask, k, space.voted_frames(stage))
            for weighted in range(len(space.weight_options)):
                for r_index, rule in enumerate(space.rules):
                    winners, ranking = decide(space, stage, rule, k, space.mask, weighted, ballots[stage.enabled, k])
                    hits = correct_of(winners.reshape(-1), space.learn_keys, space.places, learn)
                    hits = hits.reshape(count, -1).sum(axis=1)
                    rr = reciprocal_ranks(ranking.reshape(count * learn, -1), space.learn_keys, space.places, learn)
                    rr = np.round(rr.reshape(count, learn).sum(axis=1), 9)
                    scored += [Scored(-int(hits[s]), -float(rr[s]), len(space.subsets[s]), g, r_index, k, weighted, s)
                               for s in range(count)]
    return sorted(scored)


def configuration_of(space: SearchSpace, entry: Scored) -> Configuration:
    """The configuration `entry` names; its weights (when weighted) learned on every calibration frame."""
    chosen = space.subsets[entry.subset]
    w = technique_weights(space.top1_learn) if entry.weighted else None
    return Configuration(tuple(space.techniques[i] for i in chosen), space.rules[entry.rule], int(entry.k),
                         () if w is None else tuple(float(w[i]) for i in chosen), space.stages[entry.stage])


def learn_hits(space: SearchSpace, entry: Scored) -> np.ndarray:
    """(len(learn),) bool: the entry's decisions on the calibration frames are correct (as scored)."""
    winners, _ = decide(space, space.stages[entry.stage], space.rules[entry.rule], entry.k,
                        space.mask[entry.subset][None], entry.weighted)  # as searched: abstentions
    return correct_of(winners[0], space.learn_keys, space.places)


def simplicity(space: SearchSpace, entry: Scored) -> tuple:
    """The module's step 4's order: baselines (a single technique, or a rule over all techniques) first,
    then the fewest techniques; no stage before a stage; then the search's order."""
    staged = int(space.stages[entry.stage].enabled)  # a stage: one choice more than none
    if entry.size == 1 or entry.size == len(space.techniques):
        return (0, staged) + entry
    return (1, entry.size, staged) + entry


def choose(space: SearchSpace, scored: list[Scored]) -> tuple[Scored, float, int]:
    """(the choice, the noise, the configurations within it) of the module's steps 3-4 over `scored`
    (`score_configurations`')."""
    top, learn = scored[0], len(space.learn)
    per_block = np.bincount(space.block, weights=learn_hits(space, top), minlength=space.blocks)
    noise = standard_error(per_block / np.bincount(space.block, minlength=space.blocks))
    threshold = -top.minus_correct / learn - noise - 1e-12
    within = [e for e in scored if -e.minus_correct / learn >= threshold]
    return min(within, key=lambda e: simplicity(space, e)), noise, len(within)


def held_accuracy(space: SearchSpace, config: Configuration, held: np.ndarray, held_keys: np.ndarray) -> float:
    """The configuration's accuracy on the held-out frames (a stage after the rule over every frame)."""
    index = [space.techniques.index(t) for t in config.techniques]
    on = held if not config.stage.enabled else np.arange(len(space.ids))
    result = vote_batch(config.rule, space.ids[on][:, index, :config.k], space.scores[on][:, index, :config.k],
                        weights=list(config.weights) or None, tie_break=space.tie_break)
    winners = result.winners
    if config.stage.enabled:
        winners = sequence_batch(config.stage, result.ranking, result.scores, places=space.stage_places).winners[held]
    return float(correct_of(winners, held_keys, space.places).mean())


def held_out_report(space: SearchSpace, truth: Sequence[set[int]], held: np.ndarray, scored: list[Scored],
                    choice: Scored, noise: float, within: int, paper_rules: Sequence[str], started: float) -> Selection:
    """The `Selection`: the choice and the top ten on the held-out frames beside the best single
    technique, `paper_rules` over every technique at the choice's K, and the oracle; `started`: the
    search's `time.perf_counter()`."""
    held = np.asarray(held)
    held_keys = truth_keys(truth, held, space.places)
    learn, techniques = len(space.learn), space.techniques
    best = configuration_of(space, choice)
    runners_up = [(configuration_of(space, e), -e.minus_correct / learn,
                   held_accuracy(space, configuration_of(space, e), held, held_keys)) for e in scored[:10]]
    top1_held = correct_of_matrix(space.ids[held, :, 0], held_keys, space.places)
    single, learn_single = top1_held.mean(axis=0), space.top1_learn.mean(axis=0)
    paper = {rule: held_accuracy(space, Configuration(techniques, rule, best.k), held, held_keys) for rule in paper_rules}
    top = scored[0]
    return Selection(best, -choice.minus_correct / learn, held_accuracy(space, best, held, held_keys),
                     (techniques[int(np.argmax(single))], float(single.max())), paper,
                     float(top1_held.any(axis=1).mean()), len(scored), time.perf_counter() - started, runners_up,
                     top=configuration_of(space, top), top_learn_accuracy=-top.minus_correct / learn,
                     top_held_out_accuracy=runners_up[0][2], noise=noise, within_noise=within, folds=space.blocks,
                     learn_best_single=(techniques[int(np.argmax(learn_single))], float(learn_single.max())),
                     tie_break=parse_tie_break(space.tie_break))


def select_ensemble(ids: np.ndarray, scores: np.ndarray, truth: Sequence[set[int]], techniques: Sequence[str],
                    learn: np.ndarray, held: np.ndarray, rules: Sequence[str], ks: Sequence[int],
                    weighted: bool = False, tie_break: str | None = None, max_size: int = 0,
                    paper_rules: Sequence[str] = (), folds: int = FOLDS, stages: Sequence[SequenceSettings] = (),
                    reference_count: int = 0) -> Selection:
    """Search every subset of `techniques` (at most `max_size` of them; 0: any size) x `rules` x `ks`
    (x weights when `weighted`) x `stages` (default: none only) on the `learn` frames of (F, N, K)
    ballots, choose as the module says (`folds` contiguous blocks of `learn`, in its order); measure
    the choice on `held`. `reference_count`: the places the stages run over (0: the largest id + 1)."""
    started = time.perf_counter()
    check_search(ids, techniques, learn, held, ks, folds)
    space = search_space(ids, scores, truth, techniques, learn, rules, ks, weighted, tie_break, max_size, folds, stages,
                         reference_count)
    scored = score_configurations(space)
    choice, noise, within = choose(space, scored)
    return held_out_report(space, truth, held, scored, choice, noise, within, paper_rules, started)


def correct_of_matrix(top1: np.ndarray, keys: np.ndarray, places: int) -> np.ndarray:
    """(F, N) bool: each technique's top-1 id is correct for its frame."""
    f = np.arange(top1.shape[0], dtype=np.int64)[:, None]
    return (top1 != NO_DECISION) & _member(f * places + top1, keys)


VOTER_KEY = "/**/voter"  # a ROS 2 parameters file's key for a node named voter in any namespace


def voter_parameters(selection: Selection) -> dict[str, Any]:
    """The voter's parameters for the chosen configuration, as a ROS 2 parameters file's entry for a
    node named voter in any namespace (a plain `voter` key would miss a namespaced voter, silently):
    its rule, its voters, K as `ballot_depth`, the tie-break chain it was decided with, the weights
    when it has them, and its sequence stage (`sequence`, with every setting of a stage by its name)."""
    best = selection.best
    parameters: dict[str, Any] = {"rule": best.rule, "voters": list(best.techniques), "ballot_depth": best.k}
    parameters.update(dataclasses.asdict(best.stage) if best.stage.enabled else {"sequence": best.stage.sequence})
    if selection.tie_break:
        parameters["tie_break"] = ",".join(selection.tie_break)
    if best.weights:
        parameters["weights"] = ",".join(f"{t}={w:.6g}" for t, w in zip(best.techniques, best.weights))
    return {VOTER_KEY: {"ros__parameters": parameters}}


def write_voter_parameters(path: str | Path, selection: Selection, learned_on: str, measured_on: str) -> None:
    """The chosen configuration as a ROS 2 parameters file (`vpr-voter --ros-args --params-file PATH`)."""
    best = selection.best
    header = [f"# vpr-evaluate --select: {best.label()}",
              f"# chosen on {learned_on} (accuracy {selection.learn_accuracy:.3f}); on {measured_on}: "
              f"{selection.held_out_accuracy:.3f} (best single technique {selection.best_single[0]} "
              f"{selection.best_single[1]:.3f}, oracle {selection.oracle:.3f})",
              f"# the voter reads the first K = {best.k} ids of each ballot (ballot_depth); the technique nodes' "
              f"top_k must be at least {best.k}",
              f"# {VOTER_KEY}: a node named voter in any namespace (rename the key for a voter named otherwise)"]
    Path(path).write_text("\n".join(header) + "\n" + yaml.safe_dump(voter_parameters(selection), sort_keys=False))
