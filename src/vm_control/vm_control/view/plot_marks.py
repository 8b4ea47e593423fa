"""What every figure marks, from the run alone: task time, phases, pushes, perturbations, safety stops.

Task time: 0 is when the controller started (its first published state, the first mechanism
reference); every figure's time axis is ``run time - t0``. The phases of a phased trajectory are
given in trajectory time, which stands still while the controller holds the arms: they are mapped
to run time through the errors rows (their ``trajectory_time`` field). Safety stops are where the
errors rows' ``safety_stops`` count rises; perturbations where the controller's applied
perturbation is not zero; pushes where an arm's estimated external joint torque exceeds
``PUSH_TORQUE_NM`` (a person on a link; experiment 1's compliance switch reacts at 5-20 Nm).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vm_control.metrics.run_data import RunData

__all__ = ['Marks', 'PUSH_TORQUE_NM', 'marks_of', 'windows']

PUSH_TORQUE_NM = 5.0          # [Nm] |est_ext_jnt_trq| on any joint that counts as a push
_STOPS, _TRAJECTORY_TIME = 6, 8   # columns of /vm_controller/errors (vm_msgs_py.topics)


@dataclass
class Marks:
    """Times in task time [s]: the axis origin t0 is in run time."""

    t0: float = 0.0
    phases: list[tuple[str, float, float]] = field(default_factory=list)   # (name, start, end)
    stops: list[float] = field(default_factory=list)
    pushes: list[tuple[float, float]] = field(default_factory=list)
    perturbations: list[tuple[float, float]] = field(default_factory=list)

    def draw(self, ax, phases: bool = True, label: bool = True) -> None:
        """Shade pushes and perturbations, line the stops, name the phases, on one axes."""
        first = label
        for a, b in self.pushes:
            ax.axvspan(a, b, color='tab:red', alpha=0.12, label='push' if first else None)
            first = False
        first = label
        for a, b in self.perturbations:
            ax.axvspan(a, b, color='tab:purple', alpha=0.10, label='perturbation' if first else None)
            first = False
        first = label
        for t in self.stops:
            ax.axvline(t, color='k', lw=0.8, ls=':', label='safety stop' if first else None)
            first = False
        if phases:
            for name, a, _ in self.phases:
                ax.axvline(a, color='0.6', lw=0.6)
                if label:
                    ax.text(a, 1.0, f' {name}', transform=ax.get_xaxis_transform(), fontsize=7, va='top',
                            color='0.35')


def windows(t: np.ndarray, on: np.ndarray, min_s: float = 0.0) -> list[tuple[float, float]]:
    """(start, end) of each run of True in ``on`` sampled at ``t``, at least ``min_s`` long."""
    if t.size == 0 or not on.any():
        return []
    edges = np.diff(np.concatenate([[0], on.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(float(t[a]), float(t[b])) for a, b in zip(starts, ends) if t[b] - t[a] >= min_s]


def marks_of(run: RunData, scenario=None, pushes: bool = False) -> Marks:
    """The marks of ``run`` (phases need the scenario's phased trajectory; pushes only when asked:
    a squeeze of held objects is an external torque too)."""
    ref = run.mechanism_reference
    t0 = float(ref.t[0]) if ref is not None and len(ref) else 0.0
    m = Marks(t0=t0)
    err = run.errors
    if err is not None and err.values.shape[1] > _STOPS and len(err):
        stops = err.values[:, _STOPS]
        m.stops = [float(t - t0) for t in err.t[1:][np.diff(stops) > 0]]
    trajectory = getattr(scenario, 'trajectory', None)
    if trajectory is not None and hasattr(trajectory, 'phases'):
        if err is not None and err.values.shape[1] > _TRAJECTORY_TIME and len(err) > 1:
            tau, t_run = err.values[:, _TRAJECTORY_TIME], err.t
            order = np.flatnonzero(np.diff(tau, prepend=-np.inf) > 0)     # strictly rising: invertible
            to_task = lambda x: float(np.interp(x, tau[order], t_run[order]) - t0)   # noqa: E731
        else:
            to_task = float                                      # a vm-sim run: run time is trajectory time
        for ph in trajectory.phases:
            a, b = trajectory.phase_window(ph.name)
            m.phases.append((ph.name, to_task(a), to_task(b)))
    for series in run.perturbations.values():
        m.perturbations += [(a - t0, b - t0) for a, b in windows(series.t, np.abs(series.values).max(axis=1) > 0)]
    if pushes:
        for series in run.external_torques.values():
            if series.values.size:
                on = np.abs(series.values).max(axis=1) > PUSH_TORQUE_NM
                m.pushes += [(a - t0, b - t0) for a, b in windows(series.t, on, min_s=0.02)]
    return m
