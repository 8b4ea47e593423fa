"""The cell's scene (vm_control.view.scene) and its Foxglove messages (vm_control.view.scene_messages): frames
are the forward kinematics, the commanded grasp meets arm 2's flange when the chain is closed, the arms
are their URDF visuals, nothing is drawn that was not measured, and the messages read back from an
MCAP file (mcap + the protobuf schemas the file carries) are the frame that was logged."""

from __future__ import annotations

import json

import foxglove
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from integration_support import SCENARIOS
from vm_control.errors import VmError
from vm_control.method.scenario import load_scenario
from vm_control.view.scene import WORLD, CellScene, CellState, world_poses
from vm_control.view.scene_figure import pose_matrix
from vm_control.view.scene_messages import ENTITIES_TOPIC, ERRORS_TOPIC, TRANSFORMS_TOPIC, SceneChannels


@pytest.fixture(scope='module')
def sim():
    sc = load_scenario(SCENARIOS['sim_lwr_pa10_mobile'])
    return sc, CellScene(sc)


@pytest.fixture(scope='module')
def hold():
    sc = load_scenario(SCENARIOS['exp2_dual_lwr_hold'])
    return sc, CellScene(sc)


def closed_state(sc, stamp_ns: int = 1_000_000_000) -> CellState:
    """Both arms holding the object at the mechanism's start, the base at its start pose."""
    q1, q2 = sc.initial_configuration()
    base = tuple(sc.mobile_base.start) if sc.mobile_base is not None else None
    return CellState(q1, stamp_ns, q2, stamp_ns + 7, base_xytheta=base, base_stamp_ns=stamp_ns + 3,
                     q0_reference=sc.q0_init.copy(), closure_error=(1.5e-4, 2.5e-5), task_error=3e-4)


def transform(frame, child: str):
    (t,) = [t for t in frame.transforms if t.child == child]
    return t


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1))
def test_the_flange_frames_are_the_forward_kinematics_of_the_measured_joints(sim, seed):
    sc, scene = sim
    rng = np.random.default_rng(seed)
    q1, q2 = sc.arm1.model.random_q(rng), sc.arm2.model.random_q(rng)
    frame = scene.frame(CellState(q1, 11, q2, 22, base_xytheta=(1.5, 0.1, 3.0), base_stamp_ns=33))
    f1, f2 = transform(frame, 'arm1/flange'), transform(frame, 'arm2/flange')
    assert (f1.parent, f1.stamp_ns, f2.parent, f2.stamp_ns) == ('arm1/base', 11, 'arm2/base', 22)
    np.testing.assert_allclose(f1.matrix, sc.arm1.model.fk(q1), atol=1e-12)
    np.testing.assert_allclose(f2.matrix, sc.arm2.model.fk(q2), atol=1e-12)
    poses = world_poses(frame)
    T_w_mount = sc.mobile_base.model.mount_pose(1.5, 0.1, 3.0)
    np.testing.assert_allclose(poses['arm2/flange'], T_w_mount @ sc.arm2.model.fk(q2), atol=1e-12)
    np.testing.assert_allclose(poses['arm1/flange'], sc.arm1.T_world_base @ sc.arm1.model.fk(q1), atol=1e-12)


@pytest.mark.parametrize('cell', ['sim', 'hold'])
def test_the_commanded_grasp_T0_meets_arm_2s_flange_when_the_chain_is_closed(cell, request):
    sc, scene = request.getfixturevalue(cell)
    poses = world_poses(scene.frame(closed_state(sc)))
    assert set(scene.frames) <= set(poses), set(scene.frames) - set(poses)
    np.testing.assert_allclose(poses['T0'], poses['arm2/flange'], atol=1e-8)
    # the mechanism's tip is T0 before T02
    np.testing.assert_allclose(poses['mechanism'] @ sc.virtual_robot.T02, poses['T0'], atol=1e-12)


def test_the_arms_are_their_urdf_visuals_and_the_last_one_ends_at_the_flange(sim):
    sc, scene = sim
    rng = np.random.default_rng(7)
    for _ in range(20):
        q1, q2 = sc.arm1.model.random_q(rng), sc.arm2.model.random_q(rng)
        frame = scene.frame(CellState(q1, 1, q2, 2, base_xytheta=(1.5, 0.0, 3.1), base_stamp_ns=3))
        for arm, q in ((sc.arm1, q1), (sc.arm2, q2)):
            (entity,) = [e for e in frame.entities if e.id == arm.key]
            assert entity.frame == f'{arm.namespace}/base'
            assert len(entity.shapes) == len(arm.model.visual_model().geometryObjects) > 3
            assert all(s.kind == 'cylinder' and min(s.size) > 0 for s in entity.shapes)
            ends = [s.pose @ [0.0, 0.0, s.size[2] / 2, 1.0] for s in entity.shapes]
            flange = arm.model.fk(q)[:3, 3]
            assert min(np.linalg.norm(e[:3] - flange) for e in ends) < 1e-9


def test_what_was_not_measured_is_not_drawn(sim, hold):
    sc, scene = sim
    state = closed_state(sc)
    state.base_xytheta, state.q0_reference, state.closure_error = None, None, None
    frame = scene.frame(state)
    children = {t.child for t in frame.transforms}
    assert 'arm2/flange' not in children and 'mobile_base' not in children and 'T0' not in children
    assert [e.id for e in frame.entities] == ['arm1']
    sc2, scene2 = hold                      # fixed bases: both arms are known without odometry
    state2 = closed_state(sc2)
    state2.closure_error = None
    ids = [e.id for e in scene2.frame(state2).entities]
    assert ids == ['arm1', 'arm2', 'object', 'mechanism', 'grasp_target']
    (obj,) = [e for e in scene2.frame(state2).entities if e.id == 'object']
    assert not [s for s in obj.shapes if s.kind == 'text']


@pytest.mark.parametrize('bad', [np.nan, np.inf])
def test_a_state_that_is_not_a_configuration_is_refused(sim, bad):
    sc, scene = sim
    state = closed_state(sc)
    state.q2 = state.q2.copy()
    state.q2[3] = bad
    with pytest.raises(VmError, match='finite'):
        scene.frame(state)
    state = closed_state(sc)
    state.q0_reference = np.array([0.0, 0.0])
    with pytest.raises(VmError):
        scene.frame(state)


def test_the_messages_read_back_from_an_mcap_file_are_the_frame(sim, tmp_path):
    sc, scene = sim
    frames = []
    rng = np.random.default_rng(3)
    for k in range(5):
        state = closed_state(sc, stamp_ns=1_700_000_000_000_000_000 + k * 33_000_000)
        state.q1 = sc.arm1.model.random_q(rng)
        frames.append(scene.frame(state))
    context = foxglove.Context()
    path = tmp_path / 'scene.mcap'
    writer = foxglove.open_mcap(str(path), context=context)
    channels = SceneChannels(context)
    for f in frames:
        channels.log(f, log_time_ns=f.stamp_ns)
    writer.close()

    read: dict[str, list] = {TRANSFORMS_TOPIC: [], ENTITIES_TOPIC: [], ERRORS_TOPIC: []}
    with open(path, 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert schemas == {TRANSFORMS_TOPIC: 'foxglove.FrameTransforms', ENTITIES_TOPIC: 'foxglove.SceneUpdate',
                           ERRORS_TOPIC: 'vm.ClosureError'}
        for _, channel, message in reader.iter_messages():
            read[channel.topic].append(message)
        fh.seek(0)
        decoded = [(c.topic, m.log_time, d) for _, c, m, d in make_reader(
            fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=[TRANSFORMS_TOPIC, ENTITIES_TOPIC])]
    assert [len(v) for v in read.values()] == [5, 5, 5]
    transforms = [d for topic, _, d in decoded if topic == TRANSFORMS_TOPIC]
    for frame, msg in zip(frames, transforms):
        assert len(msg.transforms) == len(frame.transforms)
        for t, m in zip(frame.transforms, msg.transforms):
            assert (m.parent_frame_id, m.child_frame_id) == (t.parent, t.child)
            assert m.timestamp.seconds * 1_000_000_000 + m.timestamp.nanos == t.stamp_ns
            np.testing.assert_allclose(pose_matrix(m), t.matrix, atol=1e-12)
    updates = [d for topic, _, d in decoded if topic == ENTITIES_TOPIC]
    for frame, msg in zip(frames, updates):
        assert [e.id for e in msg.entities] == [e.id for e in frame.entities]
        (arm1,) = [e for e in msg.entities if e.id == 'arm1']
        (drawn,) = [e for e in frame.entities if e.id == 'arm1']
        assert arm1.frame_id == 'arm1/base' and len(arm1.cylinders) == len(drawn.shapes)
        for cyl, shape in zip(arm1.cylinders, drawn.shapes):
            np.testing.assert_allclose(pose_matrix(cyl.pose), shape.pose, atol=1e-12)
    errors = [json.loads(m.data) for m in read[ERRORS_TOPIC]]
    assert errors[0] == {'closure_position_m': 1.5e-4, 'closure_orientation_rad': 2.5e-5, 'task_error': 3e-4}
    assert {t.parent for t in frames[0].transforms} <= {WORLD, 'mobile_base', 'arm1/base', 'arm2/base', 'arm1/flange'}
