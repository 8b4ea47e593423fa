"""``scene.mcap``: the scene of a whole recorded run, a file Foxglove opens directly.

``vm-plot`` writes it beside the figures. It is drawn by the live view's own code
(:mod:`vm_control.view.scene`, :mod:`vm_control.view.scene_messages`) from the bag alone: one frame every
1/rate of arm 1's joint-state stamps, each with the newest state of arm 2, the odometry, the
mechanism reference and the controller's errors at that time. The bag itself is not touched (it
stays CDR, readable by ``ros2 bag``). A ``vm-sim`` run is drawn the same way, its base where the
scenario's motion puts it and its times from the trajectory's start (1970 in a viewer's clock).
"""

from __future__ import annotations

import pathlib
from typing import Callable, Iterator

import foxglove
import numpy as np

from vm_control.errors import VmError
from vm_control.metrics.run_data import RunData, Series
from vm_control.method.scenario import Scenario
from vm_control.view.scene import CellScene, CellState
from vm_control.view.scene_messages import SceneChannels

__all__ = ['SCENE_FILE', 'SCENE_RATE_HZ', 'cell_states', 'write_scene']

SCENE_FILE = 'scene.mcap'
SCENE_RATE_HZ = 30.0      # what a viewer needs; the live view's default too


def cell_states(run: RunData, scenario: Scenario, rate_hz: float = SCENE_RATE_HZ) -> Iterator[CellState]:
    """The run's cell, one state every 1/``rate_hz`` s of arm 1's joint-state stamps, each with arm 2's
    newest state at that time (from the first time both arms have one).

    Raises: VmError if the run has no joint states of one of the scenario's arms.
    """
    arms = []
    for arm in (scenario.arm1, scenario.arm2):
        series = run.joints.get(arm.namespace)
        if series is None or len(series) == 0:
            raise VmError(f'run {run.name}: no joint states of {arm.namespace}: no scene')
        arms.append((series, _joint_order(series, arm.model.joint_names)))
    (s1, order1), (s2, order2) = arms
    t1, t2 = _stamps(s1), _stamps(s2)
    both = int(np.searchsorted(t1, t2[0]))          # from the first state of arm 1 with one of arm 2 before it
    picked = [both + i for i in _every(t1[both:], 1.0 / rate_hz)]
    to_ns = _clock(run)
    for i in picked:
        t = t1[i]
        j = int(np.searchsorted(t2, t, side='right')) - 1
        state = CellState(q1=s1.values[i, order1], stamp1_ns=to_ns(t), q2=s2.values[j, order2], stamp2_ns=to_ns(t2[j]))
        odom = _newest(run.base_odom, t)
        if odom is not None:
            state.base_xytheta = tuple(float(v) for v in run.base_odom.values[odom])
            state.base_stamp_ns = to_ns(_stamps(run.base_odom)[odom])
        elif run.simulated and scenario.mobile_base is not None:     # vm-sim's base is the scenario's motion
            pose, _ = scenario.mobile_base.motion.sample(float(t), scenario.mobile_base.start)
            state.base_xytheta, state.base_stamp_ns = tuple(float(v) for v in pose), state.stamp1_ns
        ref = _newest(run.mechanism_reference, t)
        if ref is not None and scenario.virtual_robot.mechanism.task == 'joints':
            state.q0_reference = run.mechanism_reference.values[ref]
        err = _newest(run.errors, t)
        if err is not None:
            row = run.errors.values[err]
            state.task_error, state.closure_error = float(row[0]), (float(row[1]), float(row[2]))
        yield state


def write_scene(run: RunData, scenario: Scenario, path: pathlib.Path, rate_hz: float = SCENE_RATE_HZ,
                progress: Callable[[int, int], None] | None = None) -> int:
    """Write the run's scene to ``path`` (replacing it); the number of frames.

    Raises: VmError (no joint states of an arm), OSError.
    """
    states = list(cell_states(run, scenario, rate_hz))
    scene = CellScene(scenario)
    context = foxglove.Context()
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = foxglove.open_mcap(str(path), allow_overwrite=True, context=context)
    channels = SceneChannels(context)
    try:
        writer.write_metadata('vm', {'run': run.name, 'scenario': str(scenario.path), 'rate_hz': f'{rate_hz:g}'})
        for k, state in enumerate(states):
            frame = scene.frame(state)
            channels.log(frame, log_time_ns=frame.stamp_ns)
            if progress is not None and (k + 1) % 1000 == 0:
                progress(k + 1, len(states))
    finally:
        channels.close()
        writer.close()
    return len(states)


def _stamps(series: Series) -> np.ndarray:
    """Header stamps where the messages carry them, else the log times [s since the run's start]."""
    return series.stamps if series.stamps is not None else series.t


def _clock(run: RunData) -> Callable[[float], int]:
    """[s since the run's start] -> [ns since epoch], exact for times that came from ns."""
    return lambda t: run.start_ns + int(round(float(t) * 1e9))


def _every(t: np.ndarray, period_s: float) -> list[int]:
    """Indices of the first sample at or after each multiple of ``period_s`` from the first."""
    picked, due = [], -np.inf
    for i, ti in enumerate(t.tolist()):
        if ti >= due:
            picked.append(i)
            due = (ti if due == -np.inf else due) + period_s
            if due <= ti:               # a gap: start counting again from here
                due = ti + period_s
    return picked


def _newest(series: Series | None, t: float) -> int | None:
    """Index of the series' newest sample at or before ``t`` (log times), None before the first."""
    if series is None or len(series) == 0:
        return None
    i = int(np.searchsorted(series.t, t, side='right')) - 1
    return i if i >= 0 else None


def _joint_order(series: Series, names: list[str]) -> np.ndarray | slice:
    """Columns of ``series`` in the model's joint order (by name when the bag names them)."""
    if series.names and set(names) <= set(series.names):
        return np.array([series.names.index(n) for n in names])
    if series.values.shape[1] != len(names):
        raise VmError(f'joint states with {series.values.shape[1]} positions for a {len(names)}-joint arm')
    return slice(None)
