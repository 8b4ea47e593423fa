"""``vm-plot RUN --out DIR``: figures like the paper's, computed from a recorded run alone.

RUN is a bag (rosbag2 directory or .mcap, as ``vm-record`` writes) or a ``vm-sim`` output
directory. Figures (reference solid, response dashed, error below, as in the paper):

* ``base_motion.png``  -- Fig. 2: pose of base 2 in base 1 (the closure rows' reference) vs response;
* ``task.png``         -- Fig. 3/6/7: virtual-mechanism task reference vs response, with error;
* ``hold.png``         -- Fig. 9: z of the task, the velocity perturbations, the external force;
* ``snapshots.png``    -- Fig. 4: both robots at 6 instants (needs the scenario: --scenario);
plus ``metrics.json`` computed from the run: first the grasp error at every recorded joint state
(``grasp_metrics``: forward kinematics of the joint states against the mechanism reference), then
the controller's own errors, sampled at the ticks where it published its state (``*_at_ticks``:
blind to a stall, when no tick runs).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vm_control.errors import VmError  # noqa: E402
from vm_control.grasp_metrics import grasp_metrics  # noqa: E402
from vm_control.hold_metrics import hold_metrics, tool_distance  # noqa: E402
from vm_control.run_data import RunData, Series  # noqa: E402

SETTLE_S = 1.0
_COLORS = ('tab:blue', 'tab:orange', 'tab:green', 'tab:red', 'tab:purple', 'tab:brown')


def _ref_vs_response(ax_top, ax_err, ref: Series, act: Series | None, unit: str, label: str) -> None:
    for i, name in enumerate(ref.names):
        color = _COLORS[i % len(_COLORS)]
        ax_top.plot(ref.t, ref.values[:, i], '-', color=color, lw=1.2, label=f'{name} reference')
        if act is not None:
            ax_top.plot(act.t, act.values[:, i], '--', color=color, lw=1.2, label=f'{name} response')
            err = act.values[:, i] - np.interp(act.t, ref.t, ref.values[:, i])
            ax_err.plot(act.t, err * 1e3, '-', color=color, lw=1.0, label=f'{name}')
    ax_top.set_ylabel(f'{label} [{unit}]')
    ax_top.legend(loc='upper right', fontsize=7, ncol=2)
    ax_top.grid(True, alpha=0.3)
    ax_err.set_ylabel(f'error [m{unit}]')
    ax_err.set_xlabel('time [s]')
    ax_err.grid(True, alpha=0.3)
    if act is not None:
        ax_err.legend(loc='upper right', fontsize=7, ncol=3)


def figure_task(run: RunData, path: pathlib.Path) -> pathlib.Path | None:
    if run.mechanism_reference is None:
        return None
    fig, (ax, ax_err) = plt.subplots(2, 1, sharex=True, figsize=(9, 6), gridspec_kw={'height_ratios': [2, 1]})
    _ref_vs_response(ax, ax_err, run.mechanism_reference, run.mechanism_actual, 'm', 'task coordinate')
    ax.set_title(f'{run.name}: virtual-mechanism task, reference (solid) vs response (dashed)')
    return _save(fig, path)


def figure_base_motion(run: RunData, path: pathlib.Path) -> pathlib.Path | None:
    if run.closure_reference is None:
        return None
    fig, (ax, ax_err) = plt.subplots(2, 1, sharex=True, figsize=(9, 6), gridspec_kw={'height_ratios': [2, 1]})
    ref = Series(run.closure_reference.t, run.closure_reference.values[:, :3], ['x', 'y', 'z'])
    act = None if run.closure_actual is None else Series(run.closure_actual.t, run.closure_actual.values[:, :3],
                                                         ['x', 'y', 'z'])
    _ref_vs_response(ax, ax_err, ref, act, 'm', 'base 2 in base 1')
    if act is None and run.errors is not None:
        ax_err.plot(run.errors.t, run.errors.values[:, 1] * 1e3, 'k-', lw=1.0, label='|closure error|')
        ax_err.legend(loc='upper right', fontsize=7)
    ax.set_title(f'{run.name}: pose of base 2 in base 1 (closure reference solid, response dashed)')
    return _save(fig, path)


def figure_hold(run: RunData, path: pathlib.Path, distance: Series | None = None) -> pathlib.Path | None:
    """Fig. 9: the grasp/hold/release along z, the perturbations of arm 2, the external force."""
    if run.mechanism_reference is None:
        return None
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(9, 8))
    ref, act = run.mechanism_reference, run.mechanism_actual
    iz = ref.names.index('z') if 'z' in ref.names else ref.values.shape[1] - 1
    axes[0].plot(ref.t, ref.values[:, iz] * 1e3, 'k-', lw=1.2, label='reference')
    if act is not None:
        axes[0].plot(act.t, act.values[:, iz] * 1e3, 'r--', lw=1.2, label='response')
    if distance is not None:
        axes[0].plot(distance.t, distance.values[:, 0] * 1e3, 'b:', lw=1.2, label='tool distance (joint states, FK)')
    axes[0].set_ylabel('z (tool distance) [mm]')
    axes[0].set_title(f'{run.name}: grasp, hold and release')
    axes[0].legend(fontsize=7)
    perturbed = run.perturbations.get('arm2')
    if perturbed is not None:
        for i in range(min(4, perturbed.values.shape[1])):
            # measured minus commanded joint velocity, smoothed over 20 ms (finite-difference noise)
            smooth = np.convolve(perturbed.values[:, i], np.ones(10) / 10, mode='same')
            axes[1].plot(perturbed.t, smooth, lw=1.0, label=f'joint {i + 1}')
        axes[1].legend(fontsize=7, ncol=4)
    else:
        axes[1].text(0.5, 0.5, 'no perturbation recorded', ha='center', va='center', transform=axes[1].transAxes)
    axes[1].set_ylabel('arm 2: measured - commanded\njoint velocity [rad/s]')
    for arm, wrench in sorted(run.wrenches.items()):
        axes[2].plot(wrench.t, np.linalg.norm(wrench.values[:, :3], axis=1), lw=1.0, label=f'|F| {arm}')
    if run.wrenches:
        axes[2].legend(fontsize=7)
    else:
        axes[2].text(0.5, 0.5, 'no external wrench recorded', ha='center', va='center', transform=axes[2].transAxes)
    axes[2].set_ylabel('external force [N]')
    axes[2].set_xlabel('time [s]')
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return _save(fig, path)


def figure_snapshots(run: RunData, scenario, path: pathlib.Path, instants: int = 6) -> pathlib.Path | None:
    """Fig. 4: both arms as stick figures (joint origins) in the world at evenly spaced instants."""
    if scenario is None or 'arm1' not in run.joints or 'arm2' not in run.joints:
        return None
    import pinocchio as pin
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3d projection)

    q1s, q2s = run.joints['arm1'], run.joints['arm2']
    t0, t1 = max(q1s.t[0], q2s.t[0]), min(q1s.t[-1], q2s.t[-1])
    times = np.linspace(t0, t1, instants)
    fig = plt.figure(figsize=(4 * min(instants, 3), 4 * ((instants + 2) // 3)))
    for k, t in enumerate(times):
        ax = fig.add_subplot((instants + 2) // 3, min(instants, 3), k + 1, projection='3d')
        tools = []
        for arm, series, color in ((scenario.arm1, q1s, 'tab:blue'), (scenario.arm2, q2s, 'tab:orange')):
            q = series.at(np.array([t]))[0]
            T_world_base = _arm_base_pose(run, scenario, arm, t)
            model, data = arm.model.model, arm.model.model.createData()
            pin.framesForwardKinematics(model, data, q)
            pts = [T_world_base[:3, 3]] + [(T_world_base @ np.append(data.oMi[i].translation, 1.0))[:3]
                                            for i in range(1, model.njoints)]
            flange = data.oMf[model.getFrameId(arm.model.flange_frame)].translation
            pts.append((T_world_base @ np.append(flange, 1.0))[:3])
            pts = np.array(pts)
            tools.append(pts[-1])
            ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], 'o-', color=color, lw=2, ms=3)
        held = np.array(tools)           # the held object / the virtual mechanism between the tools
        ax.plot(held[:, 0], held[:, 1], held[:, 2], '-', color='tab:gray', lw=3, alpha=0.7)
        ax.set_title(f't = {t:.1f} s', fontsize=9)
        ax.set_xlabel('x [m]', fontsize=7)
        ax.set_ylabel('y [m]', fontsize=7)
        ax.set_zlabel('z [m]', fontsize=7)
        ax.set_box_aspect((1, 1, 1))
        ax.set_xlim(-0.2, 1.7)
        ax.set_ylim(-0.95, 0.95)
        ax.set_zlim(0.0, 1.9)
        ax.tick_params(labelsize=6)
    fig.suptitle(f'{run.name}: snapshots (arm 1 blue, arm 2 orange)')
    return _save(fig, path)


def _arm_base_pose(run: RunData, scenario, arm, t: float) -> np.ndarray:
    if arm.key == 'arm2' and scenario.mobile_base is not None:
        if run.base_odom is not None:
            x, y, theta = run.base_odom.at(np.array([t]))[0]
            return scenario.mobile_base.model.mount_pose(x, y, theta)
        if run.closure_reference is not None:
            T = scenario.arm1.T_world_base.copy()
            p = run.closure_reference.at(np.array([t]))[0][:3]
            T_b1_b2 = scenario.closure_reference(0.0)[0]
            T_b1_b2[:3, 3] = p
            return T @ T_b1_b2
    return arm.T_world_base


def metrics(run: RunData, distance: Series | None = None, scenario=None) -> dict:
    """The grasp error at every joint state after a 1 s settle (``grasp_metrics``, needs the scenario),
    the controller's task and closure errors at its state ticks, the tool distance (``tool_distance``)
    over a hold, the FRI link, rates of the recorded topics."""
    out: dict = {'run': run.name}
    out.update(grasp_metrics(run, scenario, SETTLE_S))
    if run.mechanism_reference is not None and run.mechanism_actual is not None:
        act = run.mechanism_actual
        ref = run.mechanism_reference.at(act.t)
        err = np.linalg.norm(act.values - ref, axis=1)
        settled = act.t >= act.t[0] + SETTLE_S
        e = err[settled] if settled.any() else err
        out.update(task_rms_at_ticks_m=float(np.sqrt(np.mean(e ** 2))), task_max_at_ticks_m=float(e.max()),
                   task_samples_at_ticks=int(e.size))
    if run.closure_reference is not None and run.closure_actual is not None:
        act = run.closure_actual
        ref = run.closure_reference.at(act.t)
        out['closure_max_at_ticks_m'] = float(np.linalg.norm(act.values[:, :3] - ref[:, :3], axis=1).max())
    elif run.errors is not None:
        out['closure_max_at_ticks_m'] = float(run.errors.values[:, 1].max())
    if run.errors is not None and run.errors.values.shape[1] >= 3:
        out['closure_max_at_ticks_rad'] = float(run.errors.values[:, 2].max())
        out['min_singular_value_at_ticks'] = float(run.errors.values[:, 3].min())
    if run.errors is not None and run.errors.values.shape[1] >= 8:
        out['safety_stops'] = int(run.errors.values[:, 6].max())
        out['rejected_inputs'] = int(run.errors.values[:, 7].max())
    hold = hold_metrics(run, distance)
    if hold is not None:
        out['hold'] = hold
    for arm, status in sorted(run.fri_status.items()):
        try:
            measurements, answers = int(status['measurements']), int(status['answers'])
        except (KeyError, ValueError):
            continue
        out.setdefault('fri', {})[arm] = {
            'measurements': measurements, 'answers': answers,
            'answered_fraction': answers / measurements if measurements else None,
            'krc_answer_rate': _number(status.get('krc_answer_rate')),
            'krc_miss_counter': _number(status.get('krc_miss_counter')),
            'command_drops': int(_number(status.get('command_drops')) or 0)}
    for kind, streams in (('joint_states', run.joints), ('commands', run.commands)):
        for arm, series in sorted(streams.items()):
            count, longest_s, over_s = series.gaps()
            out.setdefault('stream_gaps', {})[f'{arm}/{kind}'] = {
                'count': count, 'longest_s': longest_s, 'over_s': over_s}
    out['topic_counts'] = dict(run.topic_counts)
    out['topic_rates_hz'] = {k: round(v, 2) for k, v in run.topic_rates_hz.items()}
    out['skipped_messages'] = {topic: dict(reasons) for topic, reasons in sorted(run.skipped.items())}
    losses = {}
    for arm, counts in sorted(run.published.items()):
        for kind in ('joint_states', 'commands'):
            if f'{kind}_published' in counts:
                losses.setdefault(arm, {})[kind] = {
                    'published': counts[f'{kind}_published'], 'in_bag': counts[f'{kind}_in_bag'],
                    'lost': max(0, counts[f'{kind}_published'] - counts[f'{kind}_in_bag'])}
    out['losses'] = losses
    return out


def _number(text: str | None) -> float | None:
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def summary(m: dict) -> list[str]:
    """A few lines a user reads at the end of a run: errors (every joint state first), FRI link, safety stops."""
    lines = []
    if 'grasp_position_rms_m' in m:
        s = m['grasp_scoring']
        lines.append(f"grasp error at every joint state ({m['grasp_samples']} of arm 1, {s['from_s']:.1f}-"
                     f"{s['to_s']:.1f} s, by {s['time_base']}): position RMS {m['grasp_position_rms_m'] * 1e3:.3f} mm, "
                     f"max {m['grasp_position_max_m'] * 1e3:.3f} mm (at {s['position_max_at_s']:.2f} s); "
                     f"orientation RMS {m['grasp_orientation_rms_rad'] * 1e3:.3f} mrad, "
                     f"max {m['grasp_orientation_max_rad'] * 1e3:.3f} mrad")
    elif 'grasp_not_scored' in m:
        lines.append(f"grasp error at every joint state: not scored: {m['grasp_not_scored']}")
    if 'task_rms_at_ticks_m' in m:
        ticks = f"{m['task_samples_at_ticks']} " if 'task_samples_at_ticks' in m else ''
        lines.append(f"task error at the controller's {ticks}state ticks: RMS {m['task_rms_at_ticks_m'] * 1e3:.3f} mm, "
                     f"max {m['task_max_at_ticks_m'] * 1e3:.3f} mm (after {SETTLE_S:g} s)")
    if 'closure_max_at_ticks_m' in m:
        rad = f", {m['closure_max_at_ticks_rad']:.2e} rad" if 'closure_max_at_ticks_rad' in m else ''
        lines.append(f"closure error at the controller's state ticks: "
                     f"max {m['closure_max_at_ticks_m'] * 1e3:.3f} mm{rad}")
    if 'hold' in m:
        h = m['hold']
        lines.append(f"hold ({h['end_s'] - h['start_s']:.1f} s): tool distance {h['tool_distance_mean_m'] * 1e3:.2f} mm "
                     f"on average, within ±{h['deviation_from_mean_max_m'] * 1e3:.2f} mm of it; reference "
                     f"{h['reference_m'] * 1e3:.2f} mm, off by {h['deviation_from_reference_max_m'] * 1e3:.2f} mm at most")
    for arm, f in sorted(m.get('fri', {}).items()):
        rate = f", KRC answer rate {f['krc_answer_rate']:.3f}" if f.get('krc_answer_rate') is not None else ''
        lines.append(f"FRI {arm}: {f['answers']}/{f['measurements']} measurements answered{rate}, "
                     f"{f['command_drops']} drops out of command mode")
    if 'safety_stops' in m:
        lines.append(f"safety stops: {m['safety_stops']}, rejected inputs: {m['rejected_inputs']}")
    rates = {topic: hz for topic, hz in m.get('topic_rates_hz', {}).items()
             if topic.endswith(('/joint_states', '/velocity_controller/commands'))}
    if rates:
        lines.append('rates in the bag: ' + ', '.join(f'{topic} {hz:.0f} Hz' for topic, hz in sorted(rates.items())))
    losses = m.get('losses', {})
    if losses:
        parts = [f"{arm} {kind.replace('_', ' ')} {c['in_bag']}/{c['published']}"
                 for arm, kinds in sorted(losses.items()) for kind, c in sorted(kinds.items())]
        lost = sum(c['lost'] for kinds in losses.values() for c in kinds.values())
        lines.append(('nothing lost' if lost == 0 else f'{lost} messages lost') +
                     ' (in the bag / published, by the publishers\' own counts): ' + ', '.join(parts))
    for topic, reasons in sorted(m.get('skipped_messages', {}).items()):
        lines.append(f'skipped in {topic}: ' + ', '.join(f'{n} ({why})' for why, n in sorted(reasons.items())))
    gaps = m.get('stream_gaps', {})
    if gaps:
        over_ms = max(g['over_s'] for g in gaps.values()) * 1e3
        lines.append(f'gaps in the bag (receive times more than 3 periods, {over_ms:.0f} ms, apart): ' + ', '.join(
            f"{name} {g['count']} (longest {g['longest_s'] * 1e3:.0f} ms)" for name, g in sorted(gaps.items())))
    return lines


def _save(fig, path: pathlib.Path) -> pathlib.Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_all(run: RunData, scenario, out: pathlib.Path) -> list[pathlib.Path]:
    """Every figure the run has data for, and metrics.json, into ``out``; the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    distance = tool_distance(run, scenario)          # forward kinematics over the run: once, for both
    written = [p for p in (figure_base_motion(run, out / 'base_motion.png'), figure_task(run, out / 'task.png'),
                           figure_hold(run, out / 'hold.png', distance),
                           figure_snapshots(run, scenario, out / 'snapshots.png')) if p is not None]
    (out / 'metrics.json').write_text(json.dumps(metrics(run, distance, scenario), indent=2) + '\n')
    return written + [out / 'metrics.json']


def load_run(path: pathlib.Path) -> RunData:
    """A vm-sim output directory or a bag."""
    if (path / 'trajectories.csv').is_file():
        return RunData.from_sim_dir(path)
    from vm_control.run_data_bag import run_from_bag
    return run_from_bag(path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='vm-plot', description=__doc__.splitlines()[0])
    parser.add_argument('run', help='bag directory or .mcap (vm-record), or a vm-sim --out directory')
    parser.add_argument('--out', required=True, help='directory for the PNG figures and metrics.json')
    parser.add_argument('--scenario', help='scenario YAML (for the snapshots and the tool distance of a hold); default: the one the run names')
    args = parser.parse_args(argv)
    run_path = pathlib.Path(args.run)
    out = pathlib.Path(args.out)
    try:
        if not run_path.exists():
            raise VmError(f'{run_path}: no such bag or run directory')
        run = load_run(run_path)
        scenario = None
        scenario_path = args.scenario or run.scenario_path
        if scenario_path:
            from vm_control.scenario import load_scenario
            scenario = load_scenario(scenario_path)
        written = write_all(run, scenario, out)
    except (VmError, OSError) as exc:
        print(f'vm-plot: error: {exc}', file=sys.stderr)
        return 2
    for p in written:
        print(f'wrote {p}')
    for topic, reasons in sorted(run.skipped.items()):   # a faulty publisher's messages: left out, said
        print(f'vm-plot: skipped in {topic}: ' + ', '.join(f'{n} ({why})' for why, n in sorted(reasons.items())))
    return 0


if __name__ == '__main__':
    sys.exit(main())
