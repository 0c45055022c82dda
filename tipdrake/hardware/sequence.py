"""Loss, duplicate and reordering bookkeeping for uint32 sequence numbers (EGM seqno, RDT).

Both protocols number their datagrams and promise nothing else: UDP may drop, repeat or
reorder them. Classifying each arrival against the newest number seen lets the receivers
keep only fresh data and report the link quality. Pure Python, no sockets.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

_MODULUS = 1 << 32
_HALF = 1 << 31


class Arrival(enum.Enum):
    FIRST = "first"  # nothing seen before
    NEXT = "next"  # newest + 1
    GAP = "gap"  # newer than newest + 1: some were lost (or are still in flight)
    DUPLICATE = "duplicate"  # same as newest
    LATE = "late"  # older than newest: reordered (or a duplicate of an old one)
    RESTART = "restart"  # 0 after a non-zero number: the sender began a new session


@dataclass
class SequenceCounts:
    received: int = 0
    lost: int = 0  # numbers skipped by gaps (a late arrival later fills one: see `late`)
    duplicates: int = 0
    late: int = 0
    restarts: int = 0


class SequenceTracker:
    """Classifies each sequence number; numbers wrap modulo 2**32.

    `treat_zero_as_restart` is for EGM, where a robot seqno of 0 starts a new session; RDT
    numbers simply wrap.
    """

    def __init__(self, treat_zero_as_restart: bool = False):
        self._zero_restarts = treat_zero_as_restart
        self.newest: int | None = None
        self.counts = SequenceCounts()

    def classify(self, seq: int) -> Arrival:
        """Record one arrival. FIRST, NEXT, GAP and RESTART make `seq` the newest."""
        seq %= _MODULUS
        self.counts.received += 1
        if self.newest is None:
            self.newest = seq
            return Arrival.FIRST
        if self._zero_restarts and seq == 0 and self.newest != _MODULUS - 1:
            self.counts.restarts += 1
            self.newest = seq
            return Arrival.RESTART
        ahead = (seq - self.newest) % _MODULUS
        if ahead == 0:
            self.counts.duplicates += 1
            return Arrival.DUPLICATE
        if ahead >= _HALF:
            self.counts.late += 1
            return Arrival.LATE
        self.newest = seq
        if ahead == 1:
            return Arrival.NEXT
        self.counts.lost += ahead - 1
        return Arrival.GAP

    @staticmethod
    def is_fresh(arrival: Arrival) -> bool:
        """Whether the data of this arrival is newer than anything used before."""
        return arrival not in (Arrival.DUPLICATE, Arrival.LATE)
