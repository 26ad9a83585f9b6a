"""Issue 13's targets in one run: the sequence stage, the calibrated confidence and the chosen ensemble.

1. Nordland slice (../shared/data/nordland: 1,000 winter queries, summer references, 64 x 32, one
   frame of tolerance in ground_truth_new.npy): HOG and SAD run in-process (registry.create,
   fit, similarity_matrix; ballots = their top-20, as `rank` gives them). The paper's rules frame by
   frame, then the sequence stage (path at L = 5, 10, 20; hmm), on all frames, on frames 0-499 (the
   development part: the stage's defaults were chosen there and on Corridor, see --development) and
   on frames 500-999 (held out: nothing was chosen there). Beside them, in the same run, a
   full-matrix causal SeqSLAM baseline over the same two techniques (Milford and Wyeth, ICRA 2012, as
   OpenSeqSLAM computes it): each technique's difference matrix (minus its similarity) with local
   contrast enhancement (each reference's difference, per query, against the mean and sample
   deviation of the references within +-R_WINDOW / 2), the two enhanced matrices summed, then the
   straight-line search over the same velocities through the last L frames, a line that leaves the
   map not counting (OpenSeqSLAM's infinite cost). For reference, the earlier baseline without the
   contrast enhancement (rows z-scored over all references, summed) is printed too: it is not SeqSLAM.
2. Corridor (bags/corridor_ballots, the paper's eight techniques' top-20 ballots): the paper's rules
   at K = 5, 10, 20, frame by frame and followed by the path stage at L = 1..5 and by the hmm.
3. Calibration on Corridor (and on Nordland): learned on the first half of the frames, measured on
   the second (`--split blocks`): ECE, AUC-PR, recall at 100% and 99% precision, before and after.
4. Selection on Corridor: subsets x paper rules x K = 1, 5, 10, 20 (unweighted, then with weights)
   searched on the calibration split (both split styles), measured on the held-out one, beside the
   best single technique, the paper's rules and the oracle; and the search's time for 8 techniques x
   607 queries (Corridor's ballots tiled to 607 frames).
5. The live stage's cost per frame (`SequenceStage.update`) at K = 20, L = 20.
6. With --development: the measurements the stage's design was chosen on, on the development data
   only (Nordland frames 0-499, Corridor): observation variants of the path (dense prototypes over
   the same fused rankings) and the hmm's floor.
7. With --limits: what holds the path at L = 10 on Nordland below 0.93 (a diagnosis, nothing is chosen
   from it): the stage's wrong frames by kind; an upper bound for every path score that is monotone
   in each frame's fused order (the share of frames where some wrong straight path's fused ranks are
   at least as good as every true path's at each of its L frames and better at one: no monotone score
   of the window can then prefer a true path); an observation learned per fused rank; the hmm held to
   the last 10 frames; and the technique parameters beside VPR-Bench's (HOG on
   64 px with 8 px cells, SAD on the frames' own 64 x 32), each technique alone and both, full-matrix
   SeqSLAM and Borda + path at L = 10.
8. With --with-cohog: selection (as in 4) and calibration (as in 3) on Nordland over HOG, SAD and
   CoHOG (candidates 50) top-20 ballots, 500 / 500 frames a split.

    python benchmarks/bench_sequence.py [--skip-nordland] [--development] [--limits] [--with-cohog]
"""
from __future__ import annotations

import argparse
import os
import time
import warnings
from pathlib import Path
from typing import Sequence

import numpy as np

from vpr_msgs_py.numeric_pickle import load_npy
from vpr_voter.evaluation.ballots import load_ballot_bags
from vpr_voter.evaluation.calibrate import fit_calibration
from vpr_voter.evaluation.metrics import correct_matches, oracle_bound
from vpr_voter.evaluation.reliability import reliability
from vpr_voter.evaluation.selection import select_ensemble
from vpr_voter.evaluation.splits import split_frames
from vpr_voter.stages.calibration import batch_evidence
from vpr_voter.stages.sequence import SequenceSettings, SequenceStage, observations, sequence_batch
from vpr_voter.voting.rules import PAPER_RULES
from vpr_voter.voting.vote import vote_batch, warm_up

REPO = Path(__file__).resolve().parent.parent
NORDLAND = REPO.parent / "shared" / "data" / "nordland"
CORRIDOR = REPO / "bags" / "corridor_ballots"
R_WINDOW = 10  # OpenSeqSLAM's contrastEnhancement.R: references in the local contrast window
DEVELOPMENT, HELD_OUT = slice(0, 500), slice(500, 1000)  # Nordland frames: choices made on the first only
HMM_FLOORS = (0.1, 0.3, 0.5, 1.0, 2.0, 3.0)  # the development sweep of the hmm's floor


def accuracy(winners: np.ndarray, truth: list[set[int]]) -> float:
    return float(correct_matches(winners, truth).mean())


def nordland_images(folder: Path) -> list[np.ndarray]:
    import cv2

    names = sorted(os.listdir(folder), key=lambda x: int(x.split(".")[0]))  # not zero-padded: by the integer
    return [cv2.imread(str(folder / n)) for n in names]


CACHE = REPO / "out" / "bench-cache"  # ignored by git: ballots computed once per data set and technique


def nordland_similarities(cache: bool = True) -> tuple[dict[str, np.ndarray], list[set[int]]]:
    """Nordland's HOG and SAD (queries, references) similarity matrices and its ground truth; the
    matrices cached under out/bench-cache, keyed by the ground-truth file's size and time."""
    from vpr_technique_nodes import registry

    gt_file = NORDLAND / "ground_truth_new.npy"
    truth = [set(int(i) for i in row[1]) for row in load_npy(gt_file)]
    stat = gt_file.stat()
    path = CACHE / f"nordland-hog-sad-{stat.st_size}-{int(stat.st_mtime)}.npz"
    if cache and path.is_file():
        with np.load(path) as stored:
            return {name: stored[name] for name in ("hog", "sad")}, truth
    queries, references = nordland_images(NORDLAND / "query"), nordland_images(NORDLAND / "ref")
    matrices = {}
    for name in ("hog", "sad"):
        technique = registry.create(name)
        technique.fit(references)
        matrices[name] = technique.similarity_matrix(queries)
    if cache:
        CACHE.mkdir(parents=True, exist_ok=True)
        np.savez(path, **matrices)
    return matrices, truth


def top_ballots(matrices: Sequence[np.ndarray], k: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """(F, N, k) ids and scores: each technique's top-k of each row, as `top_k` ranks them."""
    from vpr_technique_nodes.technique import top_k

    rankings = [[top_k(row, k) for row in m] for m in matrices]
    return (np.stack([np.stack([r.ids.astype(np.int64) for r in rs]) for rs in rankings], axis=1),
            np.stack([np.stack([r.scores.astype(np.float64) for r in rs]) for rs in rankings], axis=1))


def local_contrast(differences: np.ndarray, window: int = R_WINDOW) -> np.ndarray:
    """SeqSLAM's local contrast enhancement of a (queries, references) difference matrix: each entry
    minus the mean, over the sample deviation, of its query's differences to the references within
    +-window // 2 of it (OpenSeqSLAM's enhanceContrast); a window without spread gives 0."""
    d = np.asarray(differences, dtype=np.float64)
    frames, places = d.shape
    zero = np.zeros((frames, 1))
    total, squares = np.hstack([zero, np.cumsum(d, axis=1)]), np.hstack([zero, np.cumsum(d * d, axis=1)])
    i = np.arange(places)
    first, last = np.maximum(i - window // 2, 0), np.minimum(i + window // 2 + 1, places)
    n = last - first
    mean = (total[:, last] - total[:, first]) / n
    variance = np.maximum((squares[:, last] - squares[:, first]) - n * mean * mean, 0.0) / np.maximum(n - 1, 1)
    deviation = np.sqrt(variance)
    return np.where(deviation > 1e-12, (d - mean) / np.where(deviation > 1e-12, deviation, 1.0), 0.0)


def causal_line_search(differences: np.ndarray, settings: SequenceSettings) -> np.ndarray:
    """(F,) winners: for frame t, the reference p whose straight line through the last n = min(L, t + 1)
    frames (passing p - floor(v j + 0.5) at frame t - j, v over the settings' velocities) has the least
    summed difference; a line that leaves the map (a place below 0) does not count."""
    frames, places = differences.shape
    shifts = settings.shifts()
    winners = np.zeros(frames, np.int64)
    for t in range(frames):
        n = min(settings.sequence_length, t + 1)
        best = np.full(places, np.inf)
        for row in shifts:
            total = np.zeros(places)
            for j in range(n):
                s = int(row[j])
                total[:s] = np.inf
                total[s:] += differences[t - j, :places - s] if s else differences[t - j]
            best = np.minimum(best, total)
        winners[t] = int(np.argmin(best))
    return winners


def seqslam(similarities: list[np.ndarray], settings: SequenceSettings, window: int = R_WINDOW) -> np.ndarray:
    """Full-matrix causal SeqSLAM over several techniques: each technique's differences (minus its
    similarities) locally contrast-enhanced, summed, then the causal line search; (F,) winners."""
    return causal_line_search(sum(local_contrast(-m, window) for m in similarities), settings)


def z_scored_rows(similarities: list[np.ndarray], settings: SequenceSettings) -> np.ndarray:
    """The earlier baseline, without SeqSLAM's contrast enhancement: rows z-scored, summed, line search."""
    fused = sum((m - m.mean(axis=1, keepdims=True)) / m.std(axis=1, keepdims=True)
                for m in (s.astype(np.float64) for s in similarities))
    return causal_line_search(-fused, settings)


def calibration_rows(name: str, ids, scores, truth, places: int, rules, ks, stages) -> None:
    learn, held = split_frames(len(ids), "blocks")
    print(f"\n{name}: calibration learned on frames 0..{learn[-1]}, measured on {held[0]}..{held[-1]} (logistic)")
    print(f"{'rule':>10} {'K':>3} {'stage':>9} {'acc':>6} | {'ECE before':>10} {'after':>6} | {'AUC-PR b':>8} {'after':>6}"
          f" | {'R@100%P b':>9} {'after':>6} | {'R@99%P b':>8} {'after':>6}")
    for k in ks:
        for rule in rules:
            result = vote_batch(rule, ids[:, :, :k], scores[:, :, :k])
            for stage_settings in stages:
                stage = sequence_batch(stage_settings, result.ranking, result.scores, places=places) \
                    if stage_settings.enabled else None
                winners = stage.winners if stage is not None else result.winners
                own = stage.confidence if stage is not None else result.confidence
                hits = correct_matches(winners, truth)
                evidence = batch_evidence(result, ids[:, :, :k], stage)
                fitted = learn[winners[learn] >= 0]
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    calibration = fit_calibration(evidence[fitted], hits[fitted])
                p = np.where(winners[held] >= 0, calibration.probabilities(evidence[held]), 0.0)
                b, a = reliability(own[held], hits[held]), reliability(p, hits[held])
                label = "none" if stage is None else (f"path L={stage_settings.sequence_length}"
                                                     if stage_settings.sequence == "path" else "hmm")
                print(f"{rule:>10} {k:>3} {label:>9} {hits[held].mean():6.3f} | {b.ece:10.3f} {a.ece:6.3f} | "
                      f"{b.auc_pr:8.3f} {a.auc_pr:6.3f} | {b.recall_at_100_precision:9.3f} {a.recall_at_100_precision:6.3f}"
                      f" | {b.recall_at_99_precision:8.3f} {a.recall_at_99_precision:6.3f}")


STAGES = (("path L=5", SequenceSettings("path", 5)), ("L=10", SequenceSettings("path", 10)),
          ("L=20", SequenceSettings("path", 20)), ("hmm", SequenceSettings("hmm")))
PARTS = (("all frames", slice(0, None)), ("frames 0-499 (development)", DEVELOPMENT),
         ("frames 500-999 (held out)", HELD_OUT))


def nordland(development: bool, limits: bool = False, with_cohog: bool = False) -> None:
    from vpr_technique_nodes import registry
    from vpr_technique_nodes.technique import top_k

    queries, references = nordland_images(NORDLAND / "query"), nordland_images(NORDLAND / "ref")
    gt = load_npy(NORDLAND / "ground_truth_new.npy")
    truth = [set(int(i) for i in row[1]) for row in gt]
    similarities, ids, scores = [], [], []
    for name in ("hog", "sad"):
        start = time.perf_counter()
        technique = registry.create(name)
        technique.fit(references)
        matrix = technique.similarity_matrix(queries)
        rankings = [top_k(row, 20) for row in matrix]
        similarities.append(matrix)
        ids.append(np.stack([r.ids.astype(np.int64) for r in rankings]))
        scores.append(np.stack([r.scores.astype(np.float64) for r in rankings]))
        print(f"Nordland {name}: {len(queries)} queries x {len(references)} references in "
              f"{time.perf_counter() - start:.1f} s; top-1 {accuracy(ids[-1][:, 0], truth):.3f}")
    ids, scores = np.stack(ids, axis=1), np.stack(scores, axis=1)
    places = len(references)
    hits = {}  # (rule, stage label) -> (F,) bool
    for rule in PAPER_RULES:
        result = vote_batch(rule, ids, scores)
        hits[rule, "frame"] = correct_matches(result.winners, truth)
        for label, settings in STAGES:
            hits[rule, label] = correct_matches(sequence_batch(settings, result.ranking, result.scores,
                                                               places=places).winners, truth)
    baselines = {}
    for length in (5, 10, 20):
        settings = SequenceSettings("path", length)
        start = time.perf_counter()
        baselines["SeqSLAM", length] = correct_matches(seqslam(similarities, settings), truth)
        seconds = time.perf_counter() - start
        baselines["z-scored rows", length] = correct_matches(z_scored_rows(similarities, settings), truth)
        print(f"full-matrix SeqSLAM, L = {length}: {seconds:.1f} s")
    print("\nNordland, HOG + SAD top-20 ballots, top-1 accuracy (one frame of tolerance); path velocities 0.8..1.2 "
          "in 5 steps, hmm band +-1 around 1 place a frame, floor 1.0")
    for part, frames in PARTS:
        print(f"\n  {part}")
        print(f"  {'':>24} {'frame':>6} {'path L=5':>9} {'L=10':>6} {'L=20':>6} {'hmm':>6}")
        for rule in PAPER_RULES:
            row = [hits[rule, "frame"][frames].mean()] + [hits[rule, label][frames].mean() for label, _ in STAGES]
            print(f"  {rule:>24} {row[0]:6.3f} {row[1]:9.3f} {row[2]:6.3f} {row[3]:6.3f} {row[4]:6.3f}")
        for name in ("SeqSLAM", "z-scored rows"):
            row = [baselines[name, n][frames].mean() for n in (5, 10, 20)]
            label = "full-matrix SeqSLAM" if name == "SeqSLAM" else "z-rows (not SeqSLAM)"
            print(f"  {label:>24} {'':>6} {row[0]:9.3f} {row[1]:6.3f} {row[2]:6.3f}")
    print("  (full-matrix SeqSLAM: HOG + SAD difference matrices, local contrast enhancement over "
          f"{R_WINDOW + 1} references, summed; causal straight lines, same velocities; z-rows: without the enhancement)")
    borda = vote_batch("borda", ids, scores)
    listed = np.array([bool(set(borda.ranking[f][borda.ranking[f] >= 0].tolist()) & truth[f]) for f in range(len(truth))])
    window = np.array([listed[max(0, f - 9):f + 1].sum() for f in range(len(truth))])
    print(f"\n  Borda's fused ranking lists a correct place in {listed.mean():.3f} of the frames; the last 10 frames "
          f"all do in {(window == np.minimum(np.arange(len(truth)) + 1, 10)).mean():.3f}, none does in "
          f"{(window == 0).mean():.3f} (a 10-frame window cannot bridge a longer gap; the hmm's belief can)")
    path10, hmm, base10 = hits["borda", "L=10"].mean(), hits["borda", "hmm"].mean(), baselines["SeqSLAM", 10].mean()
    print(f"  targets: Borda + path L = 10: {path10:.3f} (>= 0.93: {'met' if path10 >= 0.93 else 'NOT met'}); "
          f">= full-matrix SeqSLAM at L = 10 ({base10:.3f}): {'met' if path10 >= base10 else 'NOT met'}; "
          f"Borda + hmm: {hmm:.3f} (>= 0.93: {'met' if hmm >= 0.93 else 'NOT met'}; >= SeqSLAM L = 10: "
          f"{'met' if hmm >= base10 else 'NOT met'})")
    calibration_rows("Nordland HOG + SAD", ids, scores, truth, places, ("borda",), (20,),
                     (SequenceSettings(), SequenceSettings("path", 10), SequenceSettings("hmm")))
    if development:
        development_nordland(ids, scores, truth, places)
    if limits:
        nordland_limits(ids, scores, truth, places, queries, references)
    if with_cohog:
        nordland_three(ids, scores, truth, places, queries, references)


def dense_observations(result, places: int, how: str = "minmax") -> np.ndarray:
    """(F, places) observations of the fused rankings, 0 where unlisted: the stage's min-max ones
    ('minmax') or the fused rank's 1 - r / n ('rank')."""
    out = np.zeros((len(result.ranking), places))
    for f, (ranked, s) in enumerate(zip(result.ranking, result.scores)):
        keep = ranked >= 0
        if keep.any():
            out[f, ranked[keep]] = observations(ranked[keep], s[keep]) if how == "minmax" else \
                1.0 - np.arange(keep.sum()) / keep.sum()
    return out


def observation_variants(o: np.ndarray) -> dict[str, np.ndarray]:
    """The path observation variants measured on the development data (dense prototypes; higher is better)."""
    listed = o > 0
    previous = np.vstack([np.zeros((1, o.shape[1])), np.cumsum(o, axis=0)])
    t = np.arange(len(o))
    first = np.maximum(t - 20, 0)
    recent = (previous[t] - previous[first]) / np.maximum(t - first, 1)[:, None]  # mean over the 20 frames before
    local_mean = np.stack([np.convolve(row, np.ones(11) / 11, "same") for row in o])
    return {"min-max (the stage)": o, "local contrast R=4": local_contrast(o, 4),
            "local contrast R=10": local_contrast(o, 10), "minus local mean R=10": o - local_mean,
            "minus own mean, last 20 frames": np.maximum(o - recent, 0.0),
            "unlisted -0.5": np.where(listed, o, -0.5), "log(0.1 + o)": np.log(0.1 + o)}


def fused_levels(result, places: int) -> np.ndarray:
    """(F, places) each frame's fused order as levels: 0 for an unlisted place, then 1, 2, ... for the
    listed scores from the lowest up (equal scores, equal levels)."""
    levels = np.zeros((len(result.ranking), places))
    for f, (ranked, s) in enumerate(zip(result.ranking, result.scores)):
        keep = ranked >= 0
        values = np.round(s[keep], 9)
        levels[f, ranked[keep]] = 1 + np.searchsorted(np.unique(values), values)
    return levels


def dominated_frames(levels: np.ndarray, truth: list[set[int]], settings: SequenceSettings) -> np.ndarray:
    """(F,) bool: at frame t some straight path (the settings' velocities, the last min(L, t + 1) frames,
    inside the map) ending at a wrong place has levels >= those of every path ending at a correct place at
    each frame and > at one of them (or no true path exists): every path score monotone in each frame's
    levels then ranks a wrong place at least level with the best true one."""
    frames, places = levels.shape
    shifts = settings.shifts()
    out = np.zeros(frames, bool)
    for t in range(frames):
        n = min(settings.sequence_length, t + 1)
        back = t - np.arange(n)
        paths, ends = [], []
        for row in shifts:
            along = np.arange(places)[:, None] - row[None, :n]
            inside = (along >= 0).all(axis=1)
            paths.append(levels[back[None, :], np.maximum(along, 0)][inside])
            ends.append(np.arange(places)[inside])
        paths, ends = np.vstack(paths), np.concatenate(ends)
        true = np.isin(ends, list(truth[t]))
        right, wrong = paths[true], paths[~true]
        wrong = wrong[(wrong > 0).any(axis=1)]
        if not len(right):
            out[t] = True
            continue
        dominates = ((wrong[:, None, :] >= right[None]).all(axis=2) & (wrong[:, None, :] > right[None]).any(axis=2))
        out[t] = bool(dominates.all(axis=1).any())
    return out


RANKS = 41  # the rank-table path's observations: fused ranks 0..39, and one for "unlisted" (or ranked beyond)
PERCEPTRON_EPOCHS = 5


def rank_table_path(result, truth: list[set[int]], places: int, settings: SequenceSettings) -> tuple[float, float]:
    """Accuracy on frames 0-499 and 500-999 of the path whose score is the mean of g(fused rank) along it,
    with g fit to frames 0-499 (an averaged structured perceptron from g = 1 - rank / 40, unlisted 0: the
    best true path's rank histogram against the winner's; a heuristic fit, not an optimum): whether an
    observation learned per fused rank does better than the stage's min-max one, even in-sample."""
    frames = len(result.ranking)
    ranks = np.full((frames, places), RANKS - 1, np.int64)
    for f, ranked in enumerate(result.ranking):
        listed = ranked[ranked >= 0]
        ranks[f, listed] = np.minimum(np.arange(len(listed)), RANKS - 2)
    histograms, true = [], []
    for t in range(frames):
        n = min(settings.sequence_length, t + 1)
        back = t - np.arange(n)
        rows, ends = [], []
        for shift in settings.shifts():
            along = np.arange(places)[:, None] - shift[None, :n]
            inside = (along >= 0).all(axis=1)
            r = ranks[back[None, :], np.maximum(along, 0)][inside]
            h = np.zeros((len(r), RANKS))
            np.add.at(h, (np.repeat(np.arange(len(r)), n), r.ravel()), 1.0 / n)
            rows.append(h)
            ends.append(np.arange(places)[inside])
        histograms.append(np.vstack(rows))
        true.append(np.isin(np.concatenate(ends), list(truth[t])))
    g = np.maximum(0.0, 1.0 - np.arange(RANKS) / (RANKS - 1))
    g[-1] = 0.0
    total, updates = np.zeros(RANKS), 0
    for epoch in range(PERCEPTRON_EPOCHS):
        for t in np.random.default_rng(epoch).permutation(np.arange(DEVELOPMENT.start, DEVELOPMENT.stop)):
            score = histograms[t] @ g
            guess = int(np.argmax(score))
            if not true[t][guess] and true[t].any():
                g = g + 0.1 * (histograms[t][int(np.argmax(np.where(true[t], score, -np.inf)))] - histograms[t][guess])
            total += g
            updates += 1
    g = total / updates
    correct = np.array([bool(true[t][int(np.argmax(histograms[t] @ g))]) for t in range(frames)])
    return float(correct[DEVELOPMENT].mean()), float(correct[HELD_OUT].mean())


def windowed_hmm(o: np.ndarray, settings: SequenceSettings, length: int) -> np.ndarray:
    """(F,) winners of the hmm (the stage's predict and update over dense observations `o`) started
    uniform at frame t - length + 1 for each frame t: the hmm without memory beyond a window."""
    frames, places = o.shape
    low, high = settings.hmm_steps()
    winners = np.zeros(frames, np.int64)
    for t in range(frames):
        belief = np.full(places, 1.0 / places)
        for f in range(max(0, t - length + 1), t + 1):
            if f > max(0, t - length + 1):
                moved = np.zeros(places)
                for d in range(low, high + 1):
                    if d >= 0:
                        moved[d:] += belief[:places - d]
                    else:
                        moved[:d] += belief[-d:]
                belief = moved / (high - low + 1)
            belief = belief * (settings.hmm_floor + o[f])
            belief /= belief.sum()
        winners[t] = int(np.argmax(belief))
    return winners


COHOG_CANDIDATES = 50  # CoHOG's pre-selection on Nordland (bench_cohog_candidates.py: 154 ms a query, not 1.4 s)


def nordland_three(ids: np.ndarray, scores: np.ndarray, truth: list[set[int]], places: int,
                   queries: list[np.ndarray], references: list[np.ndarray]) -> None:
    """Selection and calibration on Nordland with a third technique, CoHOG (the issue's hog, sad and
    cohog ballots): 500 / 500-frame splits, far less noisy than Corridor's 56 / 55."""
    from vpr_technique_nodes import registry
    from vpr_technique_nodes.technique import Query

    start = time.perf_counter()
    cohog = registry.create("cohog", candidates=COHOG_CANDIDATES)
    cohog.fit(references)
    rankings = [cohog.rank(Query(image), ids.shape[2]) for image in queries]
    cohog_ids = np.stack([r.ids.astype(np.int64) for r in rankings])
    cohog_scores = np.stack([r.scores.astype(np.float64) for r in rankings])
    print(f"\nNordland cohog (candidates {COHOG_CANDIDATES}): {len(queries)} queries in {time.perf_counter() - start:.1f} s; "
          f"top-1 {accuracy(cohog_ids[:, 0], truth):.3f}")
    three_ids = np.concatenate([ids, cohog_ids[:, None, :]], axis=1)
    three_scores = np.concatenate([scores, cohog_scores[:, None, :]], axis=1)
    selection_rows("Nordland HOG + SAD + CoHOG", three_ids, three_scores, truth, ("hog", "sad", "cohog"))
    calibration_rows("Nordland HOG + SAD + CoHOG", three_ids, three_scores, truth, places, PAPER_RULES, (5, 20),
                     (SequenceSettings(), SequenceSettings("path", 10)))


def nordland_limits(ids: np.ndarray, scores: np.ndarray, truth: list[set[int]], places: int,
                    queries: list[np.ndarray], references: list[np.ndarray]) -> None:
    from vpr_technique_nodes import registry
    from vpr_technique_nodes.technique import top_k

    settings = SequenceSettings("path", 10)
    print("\nLimits of the path at L = 10 on Nordland (a diagnosis: nothing is chosen from it)")
    result = vote_batch("borda", ids, scores)
    stage = sequence_batch(settings, result.ranking, result.scores, places=places)
    hits = correct_matches(stage.winners, truth)
    levels = fused_levels(result, places)
    kinds = {"absent": 0, "near": 0, "far": 0}
    for t in np.flatnonzero(~hits):
        window = range(max(0, t - 9), t + 1)
        unlisted = sum(not any(levels[f, p] > 0 for p in truth[f]) for f in window)
        if unlisted >= 0.8 * len(window):
            kinds["absent"] += 1
        elif min(abs(int(stage.winners[t]) - p) for p in truth[t]) <= 20:
            kinds["near"] += 1
        else:
            kinds["far"] += 1
    print(f"  Borda + path L = 10: {int((~hits).sum())} wrong frames of {len(hits)}: {kinds['absent']} with the true place "
          f"unlisted in >= 80% of the window's fused rankings, {kinds['near']} with the winner within 20 places of the "
          f"truth (an offset along the route), {kinds['far']} a far decoy")
    for rule in ("borda", "plurality"):
        lost = dominated_frames(fused_levels(vote_batch(rule, ids, scores), places), truth, settings)
        print(f"  {rule}: a wrong path dominates every true one in {lost.mean():.3f} of the frames: no path score monotone "
              f"in the fused order exceeds {1 - lost.mean():.3f} (frames 0-499 {1 - lost[DEVELOPMENT].mean():.3f}, "
              f"500-999 {1 - lost[HELD_OUT].mean():.3f})")
    learned = rank_table_path(result, truth, places, settings)
    print(f"  a learned observation per fused rank (0..{RANKS - 2} and unlisted; the path's mean of it, fit to frames "
          f"0-499 themselves by an averaged perceptron, {PERCEPTRON_EPOCHS} epochs; not an optimum): frames "
          f"0-499 {learned[0]:.3f} (in-sample), 500-999 {learned[1]:.3f}; the stage: {hits[DEVELOPMENT].mean():.3f} / "
          f"{hits[HELD_OUT].mean():.3f}")
    for rule in ("borda", "plurality"):
        fused = vote_batch(rule, ids, scores)
        windowed = windowed_hmm(dense_observations(fused, places), SequenceSettings("hmm"), 10)
        full = sequence_batch(SequenceSettings("hmm"), fused.ranking, fused.scores, places=places).winners
        print(f"  {rule}: the hmm over the last 10 frames only (uniform 10 frames back) {accuracy(windowed, truth):.3f}, "
              f"over the whole past {accuracy(full, truth):.3f}: its memory, not its window, makes the hmm's lead")
    variants = {"hog (VPR-Bench: 512 px, 16 px cells)": ("hog", {}), "hog 64 px, 8 px cells": ("hog", {"size": 64, "cell": 8}),
                "sad (32 x 24, patch 8)": ("sad", {}), "sad 64 x 32, patch 8": ("sad", {"width": 64, "height": 32})}
    matrices = {}
    for label, (name, parameters) in variants.items():
        technique = registry.create(name, **parameters)
        technique.fit(references)
        matrices[label] = (name, technique.similarity_matrix(queries))
    print(f"  {'techniques':>62} {'top-1':>6} {'SeqSLAM L=10':>12} {'Borda+path L=10':>15}")
    for label, (name, matrix) in matrices.items():
        print(f"  {label:>62} {accuracy(np.argmax(matrix, axis=1), truth):6.3f} "
              f"{accuracy(seqslam([matrix], settings), truth):12.3f}")
    for hog in [k for k, v in matrices.items() if v[0] == "hog"]:
        for sad in [k for k, v in matrices.items() if v[0] == "sad"]:
            pair = [matrices[hog][1], matrices[sad][1]]
            rankings = [[top_k(row, 20) for row in m] for m in pair]
            pair_ids = np.stack([np.stack([r.ids.astype(np.int64) for r in rs]) for rs in rankings], axis=1)
            pair_scores = np.stack([np.stack([r.scores.astype(np.float64) for r in rs]) for rs in rankings], axis=1)
            fused = vote_batch("borda", pair_ids, pair_scores)
            path = sequence_batch(settings, fused.ranking, fused.scores, places=places).winners
            print(f"  {hog + ' + ' + sad:>62} {accuracy(fused.winners, truth):6.3f} "
                  f"{accuracy(seqslam(pair, settings), truth):12.3f} {accuracy(path, truth):15.3f}")
    print("  (top-1 of a pair: its Borda winner frame by frame)")


def development_nordland(ids: np.ndarray, scores: np.ndarray, truth: list[set[int]], places: int) -> None:
    dev = [truth[f] for f in range(DEVELOPMENT.start, DEVELOPMENT.stop)]
    print("\nDevelopment (Nordland frames 0-499 only): Borda + path L = 10, observation variants (dense prototypes "
          "of the path over the same fused rankings; lines leaving the map do not count)")
    result = vote_batch("borda", ids, scores)
    settings = SequenceSettings("path", 10)
    for how in ("minmax", "rank"):
        for name, o in observation_variants(dense_observations(result, places, how)).items():
            winners = causal_line_search(-o, settings)[DEVELOPMENT]
            print(f"  {how:>6} {name:>32}: {accuracy(winners, dev):.3f}")
    print("  (one standard error on 500 frames: ~0.018)")
    print("Development: Borda + hmm over the floor (an unlisted place's emission; the fused winner's: 1 + floor)")
    for floor in HMM_FLOORS:
        winners = sequence_batch(SequenceSettings("hmm", hmm_floor=floor), result.ranking, result.scores,
                                 places=places).winners[DEVELOPMENT]
        print(f"  floor {floor:>4}: frames 0-499 {accuracy(winners, dev):.3f}")


def corridor(development: bool) -> None:
    table = load_ballot_bags([CORRIDOR], 20)
    ids, scores, truth, places = table.ids, table.scores, table.truth, table.reference_count
    print(f"\nCorridor: {len(ids)} queries, {len(table.techniques)} techniques ({', '.join(table.techniques)})")
    print("(target: best rule + sequence >= 0.99 with L <= 5; frame by frame 0.910)")
    print(f"{'rule':>10} {'K':>3} {'frame':>6} " + " ".join(f"{'L=' + str(n):>6}" for n in range(1, 6)) + f" {'hmm':>6}")
    best = (0.0, "")
    for k in (5, 10, 20):
        for rule in PAPER_RULES:
            result = vote_batch(rule, ids[:, :, :k], scores[:, :, :k])
            row = [accuracy(sequence_batch(SequenceSettings("path", n), result.ranking, result.scores, places=places).winners,
                            truth) for n in range(1, 6)]
            hmm = accuracy(sequence_batch(SequenceSettings("hmm"), result.ranking, result.scores, places=places).winners, truth)
            for n, v in enumerate(row, 1):
                best = max(best, (v, f"{rule}, K = {k}, path L = {n}"))
            print(f"{rule:>10} {k:>3} {accuracy(result.winners, truth):6.3f} " + " ".join(f"{v:6.3f}" for v in row)
                  + f" {hmm:6.3f}")
    print(f"best rule + path with L <= 5 (the best over this grid, picked on these frames): {best[1]}: {best[0]:.3f}")
    calibration_rows("Corridor, the paper's eight", ids, scores, truth, places, PAPER_RULES, (5, 10, 20),
                     (SequenceSettings(), SequenceSettings("path", 5)))
    if development:
        development_corridor(ids, scores, truth, places)
    selection_rows("Corridor", ids, scores, truth, table.techniques)
    reps = int(np.ceil(607 / len(ids)))
    tiled_ids, tiled_scores = np.concatenate([ids] * reps)[:607], np.concatenate([scores] * reps)[:607]
    tiled_truth = (truth * reps)[:607]
    learn, held = split_frames(607, "blocks")
    s = select_ensemble(tiled_ids, tiled_scores, tiled_truth, table.techniques, learn, held, PAPER_RULES, (1, 5, 10, 20),
                        paper_rules=PAPER_RULES)
    print(f"  search time, 8 techniques x 607 queries (tiled Corridor, {len(learn)} on the calibration split), "
          f"{s.searched} configurations: {s.seconds:.1f} s (target < 30 s)")


def selection_rows(name: str, ids: np.ndarray, scores: np.ndarray, truth: list[set[int]],
                   techniques: Sequence[str]) -> None:
    """The chosen ensemble on both split styles, without and with weights, beside the best single
    technique, the paper's rules and the oracle on the held-out split (and, in hindsight, the best there)."""
    print(f"\n{name} selection: paper rules x K = 1, 5, 10, 20 x technique subsets; the simplest configuration within "
          "one standard error (5 contiguous blocks of the calibration split) of the highest score there")
    for split in ("blocks", "interleaved"):
        learn, held = split_frames(len(ids), split)
        hindsight = select_ensemble(ids, scores, truth, techniques, held, learn, PAPER_RULES, (1, 5, 10, 20))
        for weighted in (False, True):
            s = select_ensemble(ids, scores, truth, techniques, learn, held, PAPER_RULES, (1, 5, 10, 20),
                                weighted=weighted, paper_rules=PAPER_RULES)
            half_way = s.best_single[1] + (s.oracle - s.best_single[1]) / 2
            print(f"  split {split} ({len(learn)} calibration / {len(held)} held-out frames), "
                  f"{'with' if weighted else 'without'} weights:\n"
                  f"    selected {s.best.label()}: calibration split {s.learn_accuracy:.3f}, held-out {s.held_out_accuracy:.3f}\n"
                  f"    highest on the calibration split: {s.top.label()}: {s.top_learn_accuracy:.3f}, held-out "
                  f"{s.top_held_out_accuracy:.3f} (noise {s.noise:.3f}; {s.within_noise} of {s.searched} within it)\n"
                  f"    held-out: best single {s.best_single[0]} {s.best_single[1]:.3f} (on the calibration split: "
                  f"{s.learn_best_single[0]} {s.learn_best_single[1]:.3f}); oracle {s.oracle:.3f}; half way {half_way:.3f} "
                  f"({'met' if s.held_out_accuracy >= half_way - 1e-9 else 'NOT met'}); share of the gap {s.share_of_gap:.2f};"
                  f" paper rules at K = {s.best.k}: " + ", ".join(f"{rule} {v:.3f}" for rule, v in s.paper_rules.items()))
        print(f"    (hindsight, not a choice: the best configuration on the held-out split scores "
              f"{hindsight.top_learn_accuracy:.3f} there: {hindsight.top.label()}; it scores "
              f"{hindsight.top_held_out_accuracy:.3f} on the calibration split)")


def development_corridor(ids: np.ndarray, scores: np.ndarray, truth: list[set[int]], places: int) -> None:
    print("\nDevelopment (Corridor): Borda + path, observation variants (dense prototypes), L = 1..5, at K = 5 / 10 / 20")
    for k in (5, 10, 20):
        result = vote_batch("borda", ids[:, :, :k], scores[:, :, :k])
        for name, o in observation_variants(dense_observations(result, places)).items():
            row = [accuracy(causal_line_search(-o, SequenceSettings("path", n)), truth) for n in range(1, 6)]
            print(f"  K = {k:>2} {name:>32}: " + " ".join(f"{v:.3f}" for v in row))
    print("Development (Corridor): Borda + hmm over the floor, at K = 5 / 10 / 20")
    for floor in HMM_FLOORS:
        row = []
        for k in (5, 10, 20):
            result = vote_batch("borda", ids[:, :, :k], scores[:, :, :k])
            row.append(accuracy(sequence_batch(SequenceSettings("hmm", hmm_floor=floor), result.ranking, result.scores,
                                               places=places).winners, truth))
        print(f"  floor {floor:>4}: " + " ".join(f"{v:.3f}" for v in row))


def synthetic_ballots(rng: np.random.Generator, quality: np.ndarray, frames: int, places: int = 200, k: int = 6):
    """Ballots of techniques with independent errors: frame f's true place is f % places; technique n
    ranks it first with probability quality[n], else somewhere in its top-k half the time."""
    ids = np.zeros((frames, len(quality), k), np.int64)
    for f in range(frames):
        true = f % places
        for n, q in enumerate(quality):
            row = rng.choice(np.delete(np.arange(places), true), k, replace=False)
            if rng.random() < q:
                row[0] = true
            elif rng.random() < 0.5:
                row[int(rng.integers(1, k))] = true
            ids[f, n] = row
    scores = np.sort(rng.random(ids.shape), axis=2)[:, :, ::-1].copy()
    return ids, scores, [{f % places} for f in range(frames)]


def development_selection(seeds: int = 12) -> None:
    print(f"\nDevelopment (synthetic ballots, {seeds} draws): 6 techniques with independent errors (top-1 accuracy "
          "drawn from 0.3..0.8), 56 calibration and 500 held-out frames; held-out accuracy of the choice and of the "
          "highest-scoring configuration on the calibration split")
    rows = []
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        ids, scores, truth = synthetic_ballots(rng, rng.uniform(0.3, 0.8, 6), 556)
        s = select_ensemble(ids, scores, truth, tuple("abcdef"), np.arange(56), np.arange(56, 556), PAPER_RULES,
                            (1, 3, 6), paper_rules=PAPER_RULES)
        rows.append((s.held_out_accuracy, s.top_held_out_accuracy, s.best_single[1], max(s.paper_rules.values())))
    mean = np.mean(rows, axis=0)
    print(f"  mean held-out: choice {mean[0]:.3f}, highest on the calibration split {mean[1]:.3f}, best single "
          f"{mean[2]:.3f}, best paper rule over all {mean[3]:.3f}; the choice at least the highest's in "
          f"{sum(a >= b for a, b, _, _ in rows)} of {seeds}")


def live_cost() -> None:
    rng = np.random.default_rng(0)
    print("\nLive stage cost per frame (SequenceStage.update; target < 1 ms at K = 20, L = 20)")
    for voters, places in ((2, 1000), (8, 10_000), (8, 100_000)):
        # fused rankings of `voters` top-20 ballots: about 20 x voters distinct candidates around the true place
        frames = 1000
        rankings = []
        for t in range(frames):
            near = np.unique((t + rng.integers(-400, 400, 20 * voters)) % places)
            ranked = rng.permutation(near)
            rankings.append((ranked, np.sort(rng.random(len(ranked)))[::-1] * voters * 20))
        for sequence in ("path", "hmm"):
            stage = SequenceStage(SequenceSettings(sequence, 20), places=places)
            for ranked, s in rankings[:50]:
                stage.update(ranked, s)  # compiled and warm
            times = []
            for ranked, s in rankings[50:]:
                start = time.perf_counter()
                stage.update(ranked, s)
                times.append(time.perf_counter() - start)
            times = np.array(times) * 1e3
            width = int(np.mean([len(r) for r, _ in rankings]))
            print(f"  {sequence:>4}, {voters} voters (fused ranking ~{width} ids), {places} places: mean {times.mean():.3f} ms, "
                  f"p99 {np.percentile(times, 99):.3f} ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-nordland", action="store_true", help="Corridor and the live cost only")
    parser.add_argument("--development", action="store_true",
                        help="also the development measurements the stage's defaults were chosen on")
    parser.add_argument("--limits", action="store_true", help="also what limits the path at L = 10 on Nordland")
    parser.add_argument("--with-cohog", action="store_true",
                        help="also selection and calibration on Nordland with CoHOG as a third technique (+90 s)")
    args = parser.parse_args()
    warm_up(PAPER_RULES)
    if not args.skip_nordland:
        if NORDLAND.exists():
            nordland(args.development, args.limits, args.with_cohog)
        else:
            print(f"{NORDLAND} is missing: the Nordland figures are not measured")
    corridor(args.development)
    if args.development:
        development_selection()
    live_cost()


if __name__ == "__main__":
    main()
