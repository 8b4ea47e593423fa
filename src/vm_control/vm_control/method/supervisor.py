"""The command guard of the controller: run only while both arms report fresh states in command mode.

Pure logic, no ROS: the node feeds it arrivals and ticks. A short gap in an arm's states is not
a loss: a non-real-time host delays a sample now and then, and holding the arms for it while the
base drives on is what costs the closure. So an arm's state is *late* after ``stale_cycles``
periods without one (the node then bridges the gap with the state predicted from what it
commanded; :attr:`Decision.bridged` names the late ones), and *lost* only after ``loss_after_s``
(default 50 ms, the bridges' command watchdog) of wall time, once ``stale_cycles`` ticks in a row
have seen no state: a controller whose process stalled gets the states that came meanwhile
(received by its middleware threads) in the ticks after it resumes, and its first tick back does
not call them lost; ticks that come slowly (a starved controller) do not delay a loss beyond
those few ticks either. Other sources,
like the base odometry, have their own timeout. A lost arm, a rejected message, an arm out of
command mode or with an FRI quality below OK (or the base odometry lost, where one is used) stops
both arms at once; a rejected message always stops them for at least one tick, even when a good
one follows before it. When everything is back, the task fades in over ``resume_ramp_s`` and the
closure (a moving base did not wait) over the shorter ``closure_ramp_s``, each with a quintic ramp
that advances at most one period per tick, so the arms never see a velocity step (not even when
the controller's ticks come late: a stall slows the fade-in, it does not skip it).

A *fault* (:meth:`SafetySupervisor.fault`: a second producer on an input, a forged status) holds
both arms for as long as it is set, whatever arrives meanwhile; the fade-in follows once it is cleared.

The first run also waits for ``not_before_s``: the node sets it a discovery period after its start,
so that every DDS endpoint of the cell has matched before the arms move (a late match stalls a
writer's stream for a third of a second, which would be a safety stop once the arms move).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from vm_description.ramps import quintic


@dataclass
class SourceState:
    """Freshness of one input stream (an arm's joint states, or the base odometry)."""

    name: str
    stale_after_ticks: int                  # lost after this many ticks ...
    stale_after_s: float                    # ... and this long [s] without a state
    late_after_s: float = float('inf')      # [s] a gap to bridge from here on (arms only)
    last_arrival_s: float | None = None
    ticks_since: int = 0
    invalid: str | None = None          # why a message was rejected: held until a tick saw it and a good one came
    invalid_seen: bool = False          # a tick has stopped on `invalid`
    recovered: bool = False             # a good message came after the rejected one
    in_command_mode: bool | None = None  # None: unknown (no status yet)

    def fresh(self, now_s: float) -> bool:
        if self.last_arrival_s is None:
            return False
        return self.ticks_since < self.stale_after_ticks or now_s - self.last_arrival_s <= self.stale_after_s

    def late(self, now_s: float) -> bool:
        return self.last_arrival_s is not None and now_s - self.last_arrival_s > self.late_after_s


@dataclass
class Decision:
    run: bool
    scale: float          # 0..1: fades the task in after a stop (over resume_ramp_s)
    closure_scale: float  # 0..1: fades the closure rows in after a stop (over closure_ramp_s, faster)
    reason: str           # why not running ('' while running)
    changed: bool         # run/stop switched at this tick
    bridged: tuple = ()   # sources whose state is late but not lost: run on the predicted state


@dataclass
class SafetySupervisor:
    period_s: float
    stale_cycles: int = 3
    resume_ramp_s: float = 0.5
    require_command_mode: bool = True
    closure_ramp_s: float = 0.05
    loss_after_s: float = 0.05
    not_before_s: float = float('-inf')   # [s] no first run before this time (DDS discovery settling)
    sources: dict[str, SourceState] = field(default_factory=dict)
    faults: dict[str, str] = field(default_factory=dict)   # what holds the cell until cleared -> why
    stops: int = 0
    bridged_ticks: int = 0        # ticks run on a predicted state
    _running: bool = False
    _ramp_s: float = 0.0          # fade-in time so far: at most one period per tick
    _last_tick_s: float | None = None

    @property
    def running(self) -> bool:
        """Whether the last tick let the commands move the arms."""
        return self._running

    def add_source(self, name: str, needs_command_mode: bool, stale_after_s: float | None = None) -> None:
        """A stream to watch. An arm (``stale_after_s`` None) is late after ``stale_cycles`` periods and
        lost after ``loss_after_s``; another source is lost after its ``stale_after_s``."""
        late_s = self.stale_cycles * self.period_s
        after_s = max(self.loss_after_s, late_s) if stale_after_s is None else stale_after_s
        ticks = self.stale_cycles
        self.sources[name] = SourceState(name, ticks, after_s, late_s if stale_after_s is None else float('inf'),
                                         in_command_mode=None if needs_command_mode else True)

    def arrived(self, name: str, now_s: float) -> None:
        src = self.sources[name]
        src.last_arrival_s, src.ticks_since = now_s, 0
        if src.invalid_seen:
            src.invalid = None
        else:
            src.recovered = src.invalid is not None

    def rejected(self, name: str, why: str) -> None:
        """A bad message stops both arms at the next tick, even if a good one follows before it."""
        src = self.sources[name]
        src.invalid, src.invalid_seen, src.recovered = why, False, False

    def fault(self, name: str, why: str) -> bool:
        """Hold both arms while ``why`` is set for ``name`` ('' clears it); True when that changed."""
        if why == self.faults.get(name, ''):
            return False
        if why:
            self.faults[name] = why
        else:
            del self.faults[name]
        return True

    def command_mode(self, name: str, in_command_mode: bool) -> None:
        self.sources[name].in_command_mode = in_command_mode

    def tick(self, now_s: float) -> Decision:
        reason = self._why_not(now_s)
        for src in self.sources.values():
            src.ticks_since += 1
            if src.invalid is not None:
                src.invalid_seen = True
                if src.recovered:
                    src.invalid, src.recovered = None, False
        was_running = self._running
        if reason:
            self._running = False
            if was_running:
                self.stops += 1
            return Decision(False, 0.0, 0.0, reason, was_running)
        if was_running:
            self._ramp_s += min(now_s - self._last_tick_s, self.period_s)
        else:
            self._running, self._ramp_s = True, 0.0
        self._last_tick_s = now_s
        bridged = tuple(src.name for src in self.sources.values() if src.late(now_s))
        self.bridged_ticks += bool(bridged)
        return Decision(True, self._fade(self.resume_ramp_s), self._fade(self.closure_ramp_s), '', not was_running,
                        bridged)

    def _fade(self, ramp_s: float) -> float:
        return 1.0 if ramp_s <= 0.0 else quintic(self._ramp_s / ramp_s)[0]

    def _why_not(self, now_s: float) -> str:
        for name, why in self.faults.items():
            return f'{name}: {why}'
        if now_s < self.not_before_s:
            return f'DDS discovery settling ({self.not_before_s - now_s:.1f} s more)'
        for src in self.sources.values():
            if src.invalid:
                return f'{src.name}: {src.invalid}'
            if not src.fresh(now_s):
                return f'{src.name}: no state yet' if src.last_arrival_s is None else \
                    f'{src.name}: state lost ({now_s - src.last_arrival_s:.3f} s old, lost after {src.stale_after_s:g} s)'
            if self.require_command_mode and src.in_command_mode is not True:
                return f'{src.name}: not in command mode or FRI quality below OK' \
                    if src.in_command_mode is False else f'{src.name}: command mode unknown (no FRI status yet)'
        return ''
