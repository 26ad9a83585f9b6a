"""The sequence stage: its definitions checked against plain reference implementations, causality,
the live stage against the batch, resets, frames without a decision, and bad settings; and the
benchmark's full-matrix SeqSLAM baseline (local contrast enhancement, then the line search)."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from vpr_voter.stages.sequence import SequenceError, SequenceSettings, SequenceStage, observations, sequence_batch

PLACES = 60
BENCH = Path(__file__).resolve().parent.parent / "benchmarks" / "bench_sequence.py"


def random_rankings(frames: int, width: int, places: int = PLACES, seed: int = 0, empty_every: int = 7):
    """(F, width) fused rankings (-1 padded, some frames empty) and their scores (NaN padded)."""
    rng = np.random.default_rng(seed)
    ids = np.full((frames, width), -1, np.int64)
    scores = np.full((frames, width), np.nan)
    for f in range(frames):
        n = 0 if f % empty_every == 3 else int(rng.integers(1, width + 1))
        ids[f, :n] = rng.choice(places, n, replace=False)
        scores[f, :n] = np.sort(rng.integers(0, 6, n).astype(float))[::-1]  # ties included
    return ids, scores


def listed(ids, scores, f):
    keep = ids[f] >= 0
    return ids[f][keep], scores[f][keep]


def reference_observations(ids, scores):
    """Plain dict {place: observation}: min-max normalised scores, 1 when all alike."""
    if not len(ids):
        return {}
    lo, hi = min(scores), max(scores)
    return {int(i): (1.0 if hi == lo else (s - lo) / (hi - lo)) for i, s in zip(ids, scores)}


def reference_path(frames_obs, settings, places):
    """The path definition, written plainly: frames_obs is the window's {place: o} dicts, oldest first."""
    n = len(frames_obs)
    best = {}
    for v in settings.velocities():
        totals = {}
        for j in range(n):
            shift = int(np.floor(v * j + 0.5))
            for q, o in frames_obs[n - 1 - j].items():
                p = q + shift
                if p < 0 or (places and p >= places):
                    continue
                totals[p] = totals.get(p, 0.0) + o
        for p, t in totals.items():
            best[p] = max(best.get(p, -1.0), t / n)
    return sorted(best.items(), key=lambda item: (-round(item[1], 9), item[0]))


def test_observations_are_min_max_normalised_scores():
    np.testing.assert_allclose(observations(np.array([4, 7, 1]), np.array([10.0, 6.0, 2.0])), [1.0, 0.5, 0.0])
    np.testing.assert_allclose(observations(np.array([4, 7]), np.array([3.0, 3.0])), [1.0, 1.0])  # all alike
    np.testing.assert_allclose(observations(np.array([4, 7, -1]), np.array([2.0, 1.0, 0.0])), [1.0, 0.0, 0.0])
    assert observations(np.zeros(0, np.int64), np.zeros(0)).shape == (0,)


@pytest.mark.parametrize("velocities", [(0.8, 1.2, 5), (1.0, 1.0, 1), (-1.0, 2.0, 4)])
def test_path_matches_its_definition(velocities):
    settings = SequenceSettings("path", 4, *velocities)
    ids, scores = random_rankings(30, 6)
    stage = SequenceStage(settings, places=PLACES, ranking_size=1000)
    window = []
    for f in range(len(ids)):
        i, s = listed(ids, scores, f)
        window = (window + [reference_observations(i, s)])[-4:]
        expected = reference_path(window, settings, PLACES)
        got = stage.update(i, s)
        assert got.ranking.tolist() == [p for p, _ in expected]
        np.testing.assert_allclose(got.scores, [v for _, v in expected], atol=1e-9)
        assert got.winner == (expected[0][0] if expected else -1)
        assert got.confidence == pytest.approx(expected[0][1] if expected else 0.0, abs=1e-9)


def test_path_recovers_a_route_that_no_single_frame_gets_right():
    # the true place t is ranked second at every frame, behind a place that jumps at random
    rng = np.random.default_rng(1)
    stage = SequenceStage(SequenceSettings("path", 5), places=300)
    winners = []
    for t in range(40):
        decoy, filler = rng.choice(np.arange(100, 300), 2, replace=False)
        winners.append(stage.update([decoy, t, filler], [2.0, 1.0, 0.0]).winner)
    assert winners[5:] == list(range(5, 40))


def test_path_confidence_is_one_along_the_fused_winners_of_a_full_window():
    stage = SequenceStage(SequenceSettings("path", 3, 1.0, 1.0, 1))
    results = [stage.update([t, t + 50], [1.0, 0.0]) for t in range(6)]
    assert [r.winner for r in results] == list(range(6))
    assert all(r.confidence == pytest.approx(1.0) for r in results)


def test_path_keeps_candidates_inside_the_map():
    stage = SequenceStage(SequenceSettings("path", 5, 1.0, 1.0, 1), places=10)
    for t in range(5):
        result = stage.update([9], [1.0])
    assert result.ranking.max() <= 9  # the paths through 9 end at 9..13; only 9 is a place


def hmm_by_matrix(frames_obs, settings, places, with_lost=False):
    """The hmm definition with a dense transition matrix over the places and the lost state (the last
    row and column): yields the belief over the places after each frame (and P(lost) with_lost)."""
    low, high = settings.hmm_steps()
    transition = np.zeros((places + 1, places + 1))  # [q, p]: from q to p
    for q in range(places):
        for d in range(low, high + 1):
            if 0 <= q + d < places:
                transition[q, q + d] = (1 - settings.hmm_lost) / (high - low + 1)
        transition[q, places] = settings.hmm_lost
    transition[places, :places] = settings.hmm_return / places
    transition[places, places] = 1 - settings.hmm_return
    belief = np.append(np.full(places, 1.0 / places), 0.0)
    for obs in frames_obs:
        emission = np.append(np.full(places, settings.hmm_floor), settings.hmm_lost_emission)
        for p, o in obs.items():
            emission[p] += o
        belief = (belief @ transition) * emission
        belief = belief / belief.sum() if belief.sum() > 0 else np.append(np.full(places, 1.0 / places), 0.0)
        yield (belief[:places], belief[places]) if with_lost else belief[:places]


@pytest.mark.parametrize("band,velocities,floor,lost", [(1, (0.8, 1.2, 5), 1.0, (0.03, 0.3, 1.1)),
                                                       (0, (2.0, 2.0, 1), 0.1, (0.0, 0.3, 1.1)),
                                                       (3, (-1.0, 0.0, 2), 3.0, (0.2, 1.0, 3.5)),
                                                       (1, (0.8, 1.2, 5), 1.0, (0.5, 0.0, 0.5))])
def test_hmm_matches_its_definition(band, velocities, floor, lost):
    settings = SequenceSettings("hmm", 10, *velocities, hmm_band=band, hmm_floor=floor, hmm_lost=lost[0],
                                hmm_return=lost[1], hmm_lost_emission=lost[2])
    ids, scores = random_rankings(25, 5)
    stage = SequenceStage(settings, places=PLACES, ranking_size=PLACES)
    frames_obs = [reference_observations(*listed(ids, scores, f)) for f in range(len(ids))]
    for f, (belief, gone) in enumerate(hmm_by_matrix(frames_obs, settings, PLACES, with_lost=True)):
        got = stage.update(*listed(ids, scores, f))
        order = sorted(range(PLACES), key=lambda p: (-round(belief[p], 9), p))
        assert got.ranking.tolist() == order
        np.testing.assert_allclose(got.scores, belief[order], atol=1e-9)
        w = order[0]
        assert got.confidence == pytest.approx(belief[max(w - band, 0):w + band + 1].sum(), abs=1e-9)
        assert got.lost == pytest.approx(gone, abs=1e-9)
        q = belief[belief > 0] / belief.sum()
        assert got.entropy == pytest.approx(-np.sum(q * np.log(q)) / np.log(PLACES), abs=1e-9)


def off_map_rankings(seed: int = 0, places: int = 300, width: int = 10):
    """A route that leaves the map: frames 0-79 at places 0-79, 80-119 off the map (random rankings, a
    drifting decoy 200, 201, ... near the top of most), 120-199 back at places 80-159. On the map the
    true place is ranked first in 80% of the frames, elsewhere in the ranking in half of the others.
    Returns (ids, scores, true place per frame, -1 off the map)."""
    rng = np.random.default_rng(seed)
    ids = np.full((200, width), -1, np.int64)
    truth = np.full(200, -1)
    for t in range(200):
        row = rng.choice(places, width, replace=False)
        truth[t] = t if t < 80 else t - 40 if t >= 120 else -1
        if truth[t] >= 0 and rng.random() < 0.8:
            row[0] = truth[t]
        elif truth[t] >= 0 and rng.random() < 0.5:
            row[int(rng.integers(1, width))] = truth[t]
        elif truth[t] < 0 and rng.random() < 0.6:
            row[int(rng.integers(0, 3))] = 200 + t - 80
        _, first = np.unique(row, return_index=True)
        ids[t, :len(first)] = row[np.sort(first)]
    return ids, np.where(ids >= 0, np.arange(width, 0, -1.0), np.nan), truth


@pytest.mark.parametrize("seed", range(5))
def test_the_hmm_knows_when_it_is_lost_and_relocalises_after(seed):
    ids, scores, truth = off_map_rankings(seed)
    stage = sequence_batch(SequenceSettings("hmm"), ids, scores, places=300)
    on_map, off_map = slice(40, 80), slice(90, 120)  # settled on the map; 10 frames into the stretch
    back = np.flatnonzero(np.abs(stage.winners[120:] - truth[120:]) <= 1)
    assert len(back) and back[0] <= 16  # the first correct answer, frames after the map resumes (plain: never)
    assert np.mean(np.abs(stage.winners[140:] - truth[140:]) <= 1) >= 0.9
    assert stage.confidence[off_map].max() < 0.5 * np.median(stage.confidence[on_map])
    assert np.median(stage.lost[off_map]) > np.median(stage.lost[on_map])


def test_hmm_follows_a_route_through_frames_without_a_decision():
    stage = SequenceStage(SequenceSettings("hmm", hmm_band=1), places=100)
    for t in range(20):
        stage.update([t, 90 - t], [1.0, 0.2])
    results = [stage.update([], []) for _ in range(3)]  # no decision: the belief moves on by prediction
    assert [r.winner for r in results] == [20, 21, 22]


@pytest.mark.parametrize("sequence", ["path", "hmm"])
def test_live_stage_equals_the_batch_with_resets_and_empty_frames(sequence):
    settings = SequenceSettings(sequence, 6, 0.5, 1.5, 3, hmm_band=2)
    ids, scores = random_rankings(80, 8)
    starts = [0, 31, 55]
    batch = sequence_batch(settings, ids, scores, places=PLACES, ranking_size=12, starts=starts)
    stage = SequenceStage(settings, places=PLACES, ranking_size=12)
    for f in range(len(ids)):
        if f in starts:
            stage.reset()
        got, expected = stage.update(*listed(ids, scores, f)), batch.frame(f)
        assert got.winner == expected.winner
        assert (got.confidence, got.lost, got.entropy) == (expected.confidence, expected.lost, expected.entropy)
        np.testing.assert_array_equal(got.ranking, expected.ranking)
        np.testing.assert_array_equal(got.scores, expected.scores)


def test_path_without_the_map_size_equals_the_batch():
    settings = SequenceSettings("path", 5)
    ids, scores = random_rankings(40, 5, places=500, seed=3)
    batch = sequence_batch(settings, ids, scores)
    stage = SequenceStage(settings)
    for f in range(len(ids)):
        got = stage.update(*listed(ids, scores, f))
        np.testing.assert_array_equal(got.ranking, batch.frame(f).ranking)


@pytest.mark.parametrize("sequence", ["path", "hmm"])
def test_the_stage_is_causal(sequence):
    settings = SequenceSettings(sequence, 5)
    ids, scores = random_rankings(50, 6, seed=4)
    other_ids, other_scores = random_rankings(50, 6, seed=5)
    future_changed_ids, future_changed_scores = ids.copy(), scores.copy()
    future_changed_ids[30:], future_changed_scores[30:] = other_ids[30:], other_scores[30:]
    a = sequence_batch(settings, ids, scores, places=PLACES)
    b = sequence_batch(settings, future_changed_ids, future_changed_scores, places=PLACES)
    np.testing.assert_array_equal(a.ranking[:30], b.ranking[:30])
    assert not np.array_equal(a.ranking[30:], b.ranking[30:])


def test_reset_forgets_the_past():
    settings = SequenceSettings("path", 5)
    stage = SequenceStage(settings)
    for t in range(10):
        stage.update([t], [1.0])
    stage.reset()
    assert stage.update([40, 3], [1.0, 0.5]).ranking.tolist() == [40, 3]


def test_a_window_without_decisions_has_no_answer():
    stage = SequenceStage(SequenceSettings("path", 3))
    result = stage.update([], [])
    assert (result.winner, result.confidence, len(result.ranking)) == (-1, 0.0, 0)


def test_bad_settings_and_input_are_refused_with_what_to_do():
    with pytest.raises(SequenceError, match="use one of none, path, hmm"):
        SequenceSettings("viterbi")
    with pytest.raises(SequenceError, match="swap them"):
        SequenceSettings("path", velocity_min=2.0, velocity_max=1.0)
    with pytest.raises(SequenceError, match="sequence_length"):
        SequenceSettings("path", 0)
    for floor in (0.0, -1.0, float("nan")):
        with pytest.raises(SequenceError, match="hmm_floor must be in"):
            SequenceSettings("hmm", hmm_floor=floor)
    for name, value in (("hmm_lost", -0.1), ("hmm_return", 1.5), ("hmm_lost", float("nan"))):
        with pytest.raises(SequenceError, match=f"{name} must be a probability in"):
            SequenceSettings("hmm", **{name: value})
    with pytest.raises(SequenceError, match="hmm_lost_emission must be in"):
        SequenceSettings("hmm", hmm_lost_emission=0.0)
    with pytest.raises(SequenceError, match="reference set's size"):
        SequenceStage(SequenceSettings("hmm"))
    with pytest.raises(SequenceError, match="beyond the 10 places"):
        SequenceStage(SequenceSettings("path"), places=10).update([12], [1.0])
    with pytest.raises(SequenceError, match="same shape"):
        SequenceStage(SequenceSettings("path")).update([1, 2], [1.0])
    with pytest.raises(SequenceError, match="no stage"):
        SequenceStage(SequenceSettings("none"))


def test_the_hmm_emission_floor_defaults_to_a_likelihood_ratio_of_two():
    assert SequenceSettings("hmm").hmm_floor == 1.0
    standing = SequenceSettings("hmm", velocity_min=0.0, velocity_max=0.0, hmm_band=0, hmm_lost=0.0)  # stays put
    stage = SequenceStage(standing, places=4, ranking_size=4)
    result = stage.update([2, 1], [5.0, 1.0])  # observations 1 and 0: emissions 2 and 1, unlisted 1
    assert result.winner == 2
    np.testing.assert_allclose(sorted(result.scores), [0.2, 0.2, 0.2, 0.4])


@pytest.fixture(scope="module")
def bench():
    """benchmarks/bench_sequence.py as a module (its full-matrix SeqSLAM baseline)."""
    spec = importlib.util.spec_from_file_location("bench_sequence", BENCH)
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench_sequence"] = module
    spec.loader.exec_module(module)
    return module


def test_seqslam_baseline_enhances_local_contrast_as_openseqslam_does(bench):
    rng = np.random.default_rng(0)
    d = rng.random((4, 30))
    got = bench.local_contrast(d, 10)
    for q in range(4):
        for i in range(30):
            v = d[q, max(i - 5, 0):min(i + 6, 30)]  # the references within +-R/2 (OpenSeqSLAM's enhanceContrast)
            assert got[q, i] == pytest.approx((d[q, i] - v.mean()) / v.std(ddof=1))
    assert np.all(bench.local_contrast(np.ones((2, 12)), 10) == 0.0)  # no spread: no contrast


def test_seqslam_baseline_prefers_a_distinct_route_to_a_block_alike_to_every_query(bench):
    # references 20..35 resemble every query a little better than the true references do, but alike;
    # the true reference (query t: reference 60 + t) stands out from its neighbours
    rng = np.random.default_rng(1)
    frames, places = 12, 100
    similarity = 0.2 + 0.01 * rng.random((frames, places))
    similarity[:, 20:36] = 0.9 + 0.01 * rng.random((frames, 16))
    similarity[np.arange(frames), 60 + np.arange(frames)] = 0.8
    settings = SequenceSettings("path", 5, 1.0, 1.0, 1)
    winners = bench.seqslam([similarity], settings)
    assert winners[4:].tolist() == (60 + np.arange(4, frames)).tolist()
    assert all(20 <= w < 36 for w in bench.z_scored_rows([similarity], settings)[4:])  # without the enhancement


def test_seqslam_baseline_lines_do_not_leave_the_map(bench):
    d = np.zeros((3, 10))
    d[:, 0] = -5.0  # place 0 is best in every frame, but a line ending there at frame 2 started off the map
    winners = bench.causal_line_search(d, SequenceSettings("path", 3, 1.0, 1.0, 1))
    assert winners.tolist()[:1] == [0] and winners[2] != 0


@pytest.mark.slow
def test_evaluator_reports_the_stage_beside_the_frame_by_frame_rules(tmp_path):
    import json
    from pathlib import Path

    from vpr_voter.evaluation.cli import main

    ballots = Path(__file__).resolve().parent.parent / "bags" / "corridor_ballots"
    out = tmp_path / "report"
    assert main([str(ballots), "--top-k", "5", "--rules", "borda,condorcet", "--sequence", "path",
                 "--sequence-length", "4", "--sequence-sweep", "1,4", "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    sequence = report["sequence"]
    assert sequence["settings"]["sequence_length"] == 4
    for rule in ("borda", "condorcet"):
        entry = sequence["by_k"]["5"]["rules"][rule]
        assert entry["frame_accuracy"] == report["by_k"]["5"]["rules"][rule]["accuracy"]
        assert entry["accuracy"] == sequence["sweep"]["by_k"]["5"][rule]["4"]
        assert entry["accuracy"] > entry["frame_accuracy"]
    summary = (out / "summary.md").read_text()
    assert "## Sequence stage (path, L = 4" in summary and (out / "sequence-k5.png").exists()
    assert main([str(ballots), "--sequence", "path", "--velocity-min", "2", "--velocity-max", "1",
                 "--out", str(tmp_path / "bad"), "--quiet"]) != 0


@pytest.mark.parametrize("stage, kernels", [("path", ("observations", "_path_frame")),
                                            ("hmm", ("observations", "_hmm_frame", "_hmm_answer"))])
def test_warm_up_compiles_the_live_stage_before_its_first_frame(stage, kernels):
    """In a fresh process, `warm_up` leaves the live stage's kernels compiled (or loaded from the
    cache), so that the voter's first frame does not wait for them; 'none' compiles nothing."""
    import subprocess

    code = ("from vpr_voter.stages import sequence as s; "
            f"seconds = s.warm_up(s.SequenceSettings({stage!r})); assert seconds > 0; "
            "assert s.warm_up(s.SequenceSettings()) == 0; "
            f"print([len(getattr(s, k).signatures) for k in {kernels!r}])")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert all(n >= 1 for n in eval(done.stdout.strip().splitlines()[-1]))
