"""The task's response at every recorded joint state (~500 Hz), not at the controller's 31 Hz state.

The controller publishes x0 implied by the measured arms (``mechanism_actual``) every
``state_divider`` ticks, and nothing while no tick runs: a figure drawn from it hides what happens
between. Here the same x0 is computed for every joint state of arm 1 from the bag alone: arm 2's
state interpolated at its time, base 2 in base 1 from the scenario (fixed bases) or from the
recorded closure reference (a moving base), the mechanism pose the arms imply
(``VirtualRobot.mechanism_pose_from``) and its q0 (``VirtualMechanism.inverse``, warm-started from
the previous sample), then the task value.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from vm_msgs_py.conversions import quaternion_to_rotation

from vm_control.metrics.run_data import RunData, Series

__all__ = ['task_response']


def task_response(run: RunData, scenario, progress: Callable[[int, int], None] | None = None) -> Series | None:
    """x0 at arm 1's joint-state times (run time), names as the mechanism reference; None when the
    run or the scenario lacks what it needs. ``progress(done, total)`` is called every 10 %
    (a 10 min bag holds 300 000 joint states: about two minutes here)."""
    ref = run.mechanism_reference
    if scenario is None or ref is None or not {'arm1', 'arm2'} <= run.joints.keys():
        return None
    q1s, q2s = run.joints['arm1'], run.joints['arm2']
    t = q1s.t[(q1s.t >= max(q2s.t[0], ref.t[0])) & (q1s.t <= q2s.t[-1])]
    if t.size == 0:
        return None
    q1, q2 = q1s.values[np.searchsorted(q1s.t, t)], q2s.at(t)
    vr = scenario.virtual_robot
    mechanism = vr.mechanism
    T_fixed = scenario.closure_reference(0.0)[0]
    closure = run.closure_reference if scenario.mobile_base is not None else None
    if closure is not None and closure.values.shape[1] < 7:
        closure = None                            # a vm-sim run keeps the position only
    poses = closure.at(t) if closure is not None else None
    q0 = np.array(scenario.q0_init, dtype=float)
    out = np.empty((t.size, len(ref.names)))
    every = max(1, t.size // 10)
    for k in range(t.size):
        if progress is not None and k and k % every == 0:
            progress(k, t.size)
        T = T_fixed
        if poses is not None:
            x, y, z, qx, qy, qz, qw = poses[k]
            T = np.eye(4)
            T[:3, :3] = quaternion_to_rotation(qx, qy, qz, qw, 'closure reference')
            T[:3, 3] = (x, y, z)
        T0s = vr.mechanism_pose_from(q1[k], q2[k], T)
        q0 = mechanism.inverse(T0s, q0, iterations=10)
        out[k] = mechanism.task_at(q0)[0]
    return Series(t, out, list(ref.names))
