"""The mock's FRI link-quality model, from answer latency and loss over a sliding window.

No public source gives the KRC's numeric thresholds, so the mock defines its own:

* Each measurement opens a *slot* that closes when the next measurement is created (one cycle later,
  or later when the mock itself runs late). The measurement counts as **answered** when a command
  reflecting its send_seq_count (head.refl_seq_count) arrives before its slot closes, i.e. within the
  cycle; otherwise (no answer, or a late one) it counts as **missed**. Latency = arrival time of the
  answer - creation time of the measurement (so a delayed measurement's network delay counts).
* Window: the outcomes of the last N = ``window`` = 100 measurements (0.2 s at 2 ms). At start the
  window is full of misses: the quality rises only after answers come.
* Quality from the misses m in the window:

  ==============  =====================================================================
  PERFECT         m = 0: every one of the last 100 measurements answered within its cycle
  OK              m / N <= ok_miss_rate = 2 %  (at most 2 of 100 missed)
  BAD             m / N <= bad_miss_rate = 10 % (at most 10 of 100 missed)
  UNACCEPTABLE    more than 10 % missed (e.g. 11 cycles in a row = 22 ms without answers)
  ==============  =====================================================================

  The KRL side (state_machine.py) switches to command mode only from OK up (``min_for_cmd``) and
  drops back to monitor mode when the quality is UNACCEPTABLE.
* intf.stat reports over the window: answer_rate = answered / N, miss_rate = 1 - answer_rate,
  latency = mean latency of the answered [s], jitter = their standard deviation [s]; miss_counter =
  measurements missed since start (the initial empty window not included).

Answers are classified: ON_TIME (reflects the open slot), LATE (reflects an older measurement that
was not answered in time), DUPLICATE (its measurement was answered already), UNKNOWN (reflects no
measurement of the last 1024).

Cost: this runs for every arm every cycle. The rings are Python lists, not numpy arrays (they are read
and written one element at a time, and a numpy element access costs several times a list's; the sums
are the same float arithmetic), and the quality of every possible count of answered slots is graded
once, at the start, into a table.
"""

from __future__ import annotations

import math
from enum import IntEnum

from vm_fri_mock.fri import FriQuality
from vm_fri_mock.krc.config import QualityConfig

__all__ = ['RING', 'Answer', 'QualityMonitor']

RING = 1024    # sent measurements remembered (seq -> creation time)


class Answer(IntEnum):
    """How a received command relates to the measurements sent."""

    ON_TIME = 0
    LATE = 1
    DUPLICATE = 2
    UNKNOWN = 3


# Returned every cycle, as module names: an enum member looked up on its class costs ~0.2 us (3.11).
_ON_TIME, _LATE, _DUPLICATE, _UNKNOWN = Answer.ON_TIME, Answer.LATE, Answer.DUPLICATE, Answer.UNKNOWN


class QualityMonitor:
    """Slot bookkeeping and the quality of one FRI link (see the module docstring)."""

    def __init__(self, config: QualityConfig | None = None) -> None:
        self.config = config = config or QualityConfig()
        n = config.window
        self._seq = [-1] * RING
        self._sent_ns = [0] * RING
        self._answered = [False] * RING
        self._open = -1                                  # seq of the open slot
        self._open_latency = math.nan
        self._ok = [False] * n                           # outcome ring: answered within the cycle
        self._lat = [0.0] * n                            # latency [s] of answered outcomes, 0 otherwise
        self._i = 0
        self._n_ok, self._sum, self._sum2 = 0, 0.0, 0.0
        self.miss_counter = 0
        self.quality = FriQuality.UNACCEPTABLE
        self._grades = tuple(self._grade(n_ok) for n_ok in range(n + 1))   # quality by answered slots

    def close_slot(self) -> FriQuality:
        """Decide the open measurement's outcome (call when the next one is due); returns the new quality."""
        if self._open < 0:
            return self.quality
        ok = not math.isnan(self._open_latency)
        lat = self._open_latency if ok else 0.0
        i = self._i
        if self._ok[i]:
            self._n_ok -= 1
            self._sum -= self._lat[i]
            self._sum2 -= self._lat[i] ** 2
        self._ok[i], self._lat[i] = ok, lat
        if ok:
            self._n_ok += 1
            self._sum += lat
            self._sum2 += lat * lat
        else:
            self.miss_counter += 1
        self._i = (i + 1) % self.config.window
        self._open = -1
        self.quality = self._grades[self._n_ok]
        return self.quality

    def _grade(self, n_ok: int) -> FriQuality:
        """The quality with n_ok of the window's slots answered in time."""
        n = self.config.window
        miss = (n - n_ok) / n
        if miss == 0:
            return FriQuality.PERFECT
        if miss <= self.config.ok_miss_rate + 1e-12:
            return FriQuality.OK
        if miss <= self.config.bad_miss_rate + 1e-12:
            return FriQuality.BAD
        return FriQuality.UNACCEPTABLE

    def on_sent(self, seq: int, t_ns: int) -> None:
        """A measurement with send_seq_count ``seq`` was created at t_ns [ns, monotonic]; opens its slot."""
        k = seq % RING
        self._seq[k], self._sent_ns[k], self._answered[k] = seq, t_ns, False
        self._open, self._open_latency = seq, math.nan

    def on_answer(self, refl: int, t_ns: int) -> tuple[Answer, float]:
        """Classify a command reflecting ``refl``, received at t_ns; returns (kind, latency [s] or nan)."""
        k = refl % RING
        if self._seq[k] != refl:
            return _UNKNOWN, math.nan
        latency = (t_ns - self._sent_ns[k]) * 1e-9
        if self._answered[k]:
            return _DUPLICATE, latency
        self._answered[k] = True
        if refl == self._open:
            self._open_latency = latency
            return _ON_TIME, latency
        return _LATE, latency

    def statistics(self) -> tuple[float, float, float, float, int]:
        """(answer_rate, latency_s, jitter_s, miss_rate, miss_counter): intf.stat in its field order."""
        answer_rate = self._n_ok / self.config.window
        return answer_rate, self.latency_s, self.jitter_s, 1.0 - answer_rate, self.miss_counter

    @property
    def answer_rate(self) -> float:
        return self._n_ok / self.config.window

    @property
    def miss_rate(self) -> float:
        return 1.0 - self.answer_rate

    @property
    def latency_s(self) -> float:
        """Mean latency [s] of the answered measurements in the window (0 when none)."""
        return self._sum / self._n_ok if self._n_ok else 0.0

    @property
    def jitter_s(self) -> float:
        """Standard deviation [s] of those latencies."""
        if self._n_ok < 2:
            return 0.0
        mean = self._sum / self._n_ok
        return math.sqrt(max(self._sum2 / self._n_ok - mean * mean, 0.0))
