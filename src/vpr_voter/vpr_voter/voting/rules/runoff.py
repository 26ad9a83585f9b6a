"""Runoff rules: rounds of counting and elimination. IRV, contingent vote, Coombs, Baldwin, Nanson.

In every round each ballot counts for its highest-ranked candidate still standing (its first
preference); a ballot that ranks none of them is exhausted and drops out. A majority means more
than half of the weight of the ballots not exhausted. Ties in elimination remove the candidate
that is last in the tie-break order. Ranking scores: the round a candidate was eliminated in
(later = better); the winner and the candidates standing at the end rank above, by their final
count.
"""
from __future__ import annotations

import numpy as np

from vpr_voter.voting.compiled import inline_kernel, kernel
from vpr_voter.voting.profile import rounded
from vpr_voter.voting.rules.counting import best, first_preferences, most_then_last, ratio, worst
from vpr_voter.voting.rules.positional import PAPER
from vpr_voter.voting.rules.registry import Option, rule

NON_EXHAUSTED_SHARE = "winner's share of the non-exhausted ballots in the final round"
BORDA_SHARE = "winner's Borda points / the most possible, in the last round with two or more candidates"
ONE, SIMULTANEOUS = 0, 1  # IRV's `elimination` choices


@inline_kernel
def _first_round(candidates):
    """The state of an elimination before its first round: every candidate `active` and `standing` (their labels,
    ascending), no `score` yet, none marked `out`."""
    return (np.ones(candidates, np.bool_), np.arange(candidates), np.zeros(candidates),
            np.zeros(candidates, np.bool_))


@inline_kernel
def _count_round(frame, active, standing, counts):
    """A round's first preferences among the `active` candidates into `counts`: the weight of the ballots
    still continuing, and the leader's count among `standing`."""
    continuing = first_preferences(frame, active, counts)
    return continuing, counts[best(counts, standing, frame.tie)]


@inline_kernel
def _finish(score, standing, counts, total, round_no):
    """The candidates still standing score above every eliminated one, by their final count."""
    for c in standing:
        score[c] = round_no + 1.0 + counts[c] / (total + 1.0)


@inline_kernel
def _eliminate(score, active, standing, out, round_no):
    """Take the labels marked `out` off `standing` (returned) and `active`; they score the round."""
    kept = 0
    for c in standing:
        if out[c]:
            score[c] = round_no
            active[c] = False
        else:
            standing[kept] = c
            kept += 1
    return standing[:kept]


@rule("contingent", confidence="winner's share of the non-exhausted ballots in the deciding round",
      reference=PAPER, paper=True)
@kernel
def contingent(frame, options):
    """A majority of first preferences wins; otherwise all but the two leaders are eliminated at
    once and each ballot counts for the finalist it ranks higher (ballots ranking neither are
    exhausted)."""
    counts = np.empty(frame.candidates)
    continuing = first_preferences(frame, np.ones(frame.candidates, np.bool_), counts)
    score = counts / (continuing + 1.0)
    leader = best(counts, frame.every, frame.tie)
    if rounded(counts[leader]) > rounded(continuing / 2):
        return score, ratio(counts[leader], continuing), False
    second = best(counts, frame.every[frame.every != leader], frame.tie)
    finalists = np.array([leader, second]) if second >= 0 else np.array([leader])
    standing = np.zeros(frame.candidates, np.bool_)
    standing[finalists] = True
    final = np.empty(frame.candidates)
    final_continuing = first_preferences(frame, standing, final)
    _finish(score, finalists, final, final_continuing, 0)
    winner = best(final, finalists, frame.tie)
    return score, ratio(final[winner], final_continuing), False


@rule("irv", confidence=NON_EXHAUSTED_SHARE, reference="Hare 1859; " + PAPER, paper=True,
      options={"elimination": Option("one", choices=("one", "simultaneous"))})
@kernel
def irv(frame, options):
    """Instant-runoff: eliminate the candidate with the fewest first preferences (one at a time,
    the last in tie-break order; `elimination=simultaneous`: all tied for fewest together, and
    when all standing are tied they all win), transferring ballots, until one holds a majority of
    the non-exhausted ballots."""
    # Candidates without a first preference are eliminated together: removing them changes no
    # count, so this equals removing them one by one.
    simultaneous = options[0] == SIMULTANEOUS
    active, standing, score, out = _first_round(frame.candidates)
    counts = np.empty(frame.candidates)
    round_no = 0
    while len(standing):
        round_no += 1
        continuing, lead = _count_round(frame, active, standing, counts)
        fewest = rounded(counts[worst(counts, standing, frame.tie)])
        tied = True
        zero = False
        for c in standing:
            key = rounded(counts[c])
            tied = tied and key == fewest
            zero = zero or key == 0
        if rounded(lead) > rounded(continuing / 2) or (simultaneous and tied):
            _finish(score, standing, counts, continuing, round_no)
            return score, ratio(lead, continuing), False
        for c in standing:
            out[c] = rounded(counts[c]) == 0 if zero else simultaneous and rounded(counts[c]) == fewest
        if not zero and not simultaneous:
            out[worst(counts, standing, frame.tie)] = True
        standing = _eliminate(score, active, standing, out, round_no)
    return score, 0.0, False


@rule("coombs", confidence=NON_EXHAUSTED_SHARE, reference="Coombs 1964")
@kernel
def coombs(frame, options):
    """Until a candidate holds a majority of first preferences (or stands alone), eliminate the
    one with the most last places. A ballot's last place among the standing candidates is its
    lowest-ranked one when it ranks them all; otherwise its weight is split evenly among those it
    leaves unranked. Exhausted ballots give no last place."""
    active, standing, score, out = _first_round(frame.candidates)
    counts = np.empty(frame.candidates)
    last = np.empty(frame.candidates)
    round_no = 0
    while len(standing):
        round_no += 1
        continuing, lead = _count_round(frame, active, standing, counts)
        if rounded(lead) > rounded(continuing / 2) or len(standing) == 1:
            _finish(score, standing, counts, continuing, round_no)
            return score, ratio(lead, continuing), False
        _last_places(frame, active, standing, last)
        out[most_then_last(last, standing, frame.tie)] = True
        standing = _eliminate(score, active, standing, out, round_no)
    return score, 0.0, False


@inline_kernel
def _last_places(frame, active, standing, last):
    """Fill last (C,) with the weight of the ballots that place each standing candidate last (see
    `coombs`). A ballot ranking k of the S standing candidates, 0 < k < S, gives w / (S - k) to
    every standing candidate less the k it ranks."""
    last[:] = 0.0
    to_every = 0.0  # the shares of the ballots that leave some standing candidates unranked
    for i in range(len(frame.lengths)):
        lowest = -1
        count = 0
        for j in range(frame.lengths[i]):
            c = frame.labels[i, j]
            if active[c]:
                lowest = c
                count += 1
        if count == len(standing):
            last[lowest] += frame.weights[i]
        elif count:
            share = frame.weights[i] / (len(standing) - count)
            to_every += share
            for j in range(frame.lengths[i]):
                if active[frame.labels[i, j]]:
                    last[frame.labels[i, j]] -= share
    for c in standing:
        last[c] += to_every


@inline_kernel
def _borda_among(frame, active, points):
    """Fill points (C,) with the Borda points counting only standing candidates (K' - j' for the
    j'-th standing id of a ballot ranking K' standing ids); return the most a candidate could get."""
    points[:] = 0.0
    maximum = 0.0
    for i in range(len(frame.lengths)):
        standing = 0
        for j in range(frame.lengths[i]):
            if active[frame.labels[i, j]]:
                standing += 1
        place = 0
        for j in range(frame.lengths[i]):
            c = frame.labels[i, j]
            if active[c]:
                points[c] += (standing - place) * frame.weights[i]
                place += 1
        maximum += frame.weights[i] * standing
    return maximum


@kernel
def _borda_elimination(frame, below_mean):
    """Baldwin's (one lowest at a time) or Nanson's (all below the mean) rounds of Borda counts
    among the standing candidates, until one remains or none is eliminated."""
    active, standing, score, out = _first_round(frame.candidates)
    confidence = 1.0 if frame.candidates == 1 else 0.0  # a lone candidate is certain
    points = np.empty(frame.candidates)
    round_no = 0
    while True:
        round_no += 1
        maximum = _borda_among(frame, active, points)
        eliminating = False
        if len(standing) >= 2:
            confidence = ratio(points[best(points, standing, frame.tie)], maximum)
            if below_mean:
                points_sum = 0.0
                for c in standing:
                    points_sum += points[c]
                mean = rounded(points_sum / len(standing))
                for c in standing:
                    out[c] = rounded(points[c]) < mean
                    eliminating = eliminating or out[c]
            else:
                out[worst(points, standing, frame.tie)] = True
                eliminating = True
        if not eliminating:
            _finish(score, standing, points, maximum, round_no)
            return score, confidence, False
        standing = _eliminate(score, active, standing, out, round_no)


@rule("baldwin", confidence=BORDA_SHARE, reference="Baldwin 1926")
@kernel
def baldwin(frame, options):
    """Eliminate the candidate with the lowest Borda score among the standing candidates, one at a
    time, recounting Borda each round, until one remains."""
    return _borda_elimination(frame, False)


@rule("nanson", confidence=BORDA_SHARE, reference="Nanson 1882")
@kernel
def nanson(frame, options):
    """Nanson (strict): eliminate at once every candidate whose Borda score among the standing
    candidates is below their mean, until one remains or all have equal scores."""
    return _borda_elimination(frame, True)
