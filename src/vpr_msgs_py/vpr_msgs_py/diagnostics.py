"""Diagnostic statuses as data (published as diagnostic_msgs by `vpr_msgs_py.ros.diagnostics`), and the
names the vpr nodes give them: the one place where a status name is made (`status_name`) and read
(`parse_status_name`), so the nodes, `vpr-launch`, `vpr-play` and the tests agree.

A status name is "NODE: KIND[ SUBJECT]", NODE the node's fully qualified name:
- "NODE: technique LABEL": a technique node's frames (value `ballot_subscribers`: the readers its ballot
  writer has matched);
- "NODE: ballots of TECHNIQUE": the voter's ballots of one technique;
- "NODE: decisions": the voter's decisions (value `match_subscribers`: the readers of its matches).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

TECHNIQUE, BALLOTS_OF, DECISIONS = "technique", "ballots of", "decisions"
KINDS = (TECHNIQUE, BALLOTS_OF, DECISIONS)
BALLOT_READERS = "ballot_subscribers"  # a technique status's value: readers matched to its ballot writer
MATCH_READERS = "match_subscribers"  # the decisions status's value: readers matched to the match writer


@dataclass(frozen=True)
class Status:
    name: str
    level: str  # "OK", "WARN" or "ERROR"
    message: str
    hardware_id: str
    values: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class StatusName:
    node: str
    kind: str  # one of KINDS
    subject: str  # the technique's label or name; "" for decisions


def status_name(node: str, kind: str, subject: str = "") -> str:
    """The name of a vpr node's status: "NODE: KIND SUBJECT", or "NODE: decisions" (no subject)."""
    if kind not in KINDS:
        raise ValueError(f"unknown status kind {kind!r}; kinds: {', '.join(KINDS)}")
    if bool(subject) != (kind != DECISIONS):
        raise ValueError(f"a {kind!r} status {'has no' if kind == DECISIONS else 'needs a'} subject")
    return f"{node}: {kind} {subject}" if subject else f"{node}: {kind}"


def parse_status_name(name: str) -> StatusName | None:
    """The node, kind and subject of a vpr node's status name (`status_name`), None for any other name."""
    node, colon, rest = name.partition(": ")
    if not colon or not node:
        return None
    if rest == DECISIONS:
        return StatusName(node, DECISIONS, "")
    for kind in (TECHNIQUE, BALLOTS_OF):
        if rest.startswith(kind + " ") and rest[len(kind) + 1:]:
            return StatusName(node, kind, rest[len(kind) + 1:])
    return None


def ballot_readers(name: str, values: Mapping[str, str]) -> tuple[str, int] | None:
    """(node, readers its ballot writer has matched) of a technique node's status, None for any other status."""
    parsed = parse_status_name(name)
    readers = str(values.get(BALLOT_READERS, ""))
    return (parsed.node, int(readers)) if parsed and parsed.kind == TECHNIQUE and readers.isdigit() else None
