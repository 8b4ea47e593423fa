"""``scene.png``: a picture of the scene in ``scene.mcap``, read back from the file, as Foxglove's 3D
panel would show it (matplotlib, no screen). Three instants of the run side by side.

It reads the file with the ``mcap`` library and the protobuf schemas the file carries, so the
picture is also a check that the file says what the live view shows.
"""

from __future__ import annotations

import bisect
import pathlib
from typing import Any

import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap_protobuf.decoder import DecoderFactory  # noqa: E402

from vm_control.view.scene import compose  # noqa: E402
from vm_control.view.scene_messages import ENTITIES_TOPIC, TRANSFORMS_TOPIC  # noqa: E402
from vm_msgs_py.conversions import quaternion_to_rotation  # noqa: E402

__all__ = ['read_scene', 'pose_matrix', 'draw_scene_figure']


def read_scene(path: pathlib.Path) -> dict[str, list[tuple[int, Any]]]:
    """topic -> [(log time [ns], decoded protobuf message)] of the scene's protobuf channels."""
    out: dict[str, list[tuple[int, Any]]] = {TRANSFORMS_TOPIC: [], ENTITIES_TOPIC: []}
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(topics=list(out)):
            out[channel.topic].append((message.log_time, decoded))
    return out


def pose_matrix(pose_or_transform: Any) -> np.ndarray:
    """(4, 4) of a foxglove Pose (position, orientation) or FrameTransform (translation, rotation)."""
    if hasattr(pose_or_transform, 'translation'):
        p, q = pose_or_transform.translation, pose_or_transform.rotation
    else:
        p, q = pose_or_transform.position, pose_or_transform.orientation
    T = np.eye(4)
    T[:3, :3] = quaternion_to_rotation(q.x, q.y, q.z, q.w)
    T[:3, 3] = (p.x, p.y, p.z)
    return T


def _world_poses(transforms: Any) -> dict[str, np.ndarray]:
    return compose({t.child_frame_id: (t.parent_frame_id, pose_matrix(t)) for t in transforms.transforms})


def _draw_entity(ax, entity: Any, T_world_frame: np.ndarray) -> list[np.ndarray]:
    """Draw one SceneEntity; the world points it covers (for the axis limits)."""
    pts = []

    def colour(c) -> tuple[float, float, float, float]:
        return (c.r, c.g, c.b, max(c.a, 0.3))

    for c in entity.cylinders:
        T = T_world_frame @ pose_matrix(c.pose)
        half = T[:3, 2] * c.size.z / 2
        ends = np.array([T[:3, 3] - half, T[:3, 3] + half])
        ax.plot(*ends.T, color=colour(c.color), linewidth=max(1.0, 60 * c.size.x), solid_capstyle='butt')
        pts += list(ends)
    for b in entity.cubes:
        T = T_world_frame @ pose_matrix(b.pose)
        h = np.array([b.size.x, b.size.y, b.size.z]) / 2
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
        world = (T[:3, :3] @ corners.T).T + T[:3, 3]
        for i in range(8):
            for j in range(i + 1, 8):
                if np.count_nonzero(corners[i] != corners[j]) == 1:
                    ax.plot(*world[[i, j]].T, color=colour(b.color), linewidth=0.8)
        pts += list(world)
    for s in entity.spheres:
        p = (T_world_frame @ pose_matrix(s.pose))[:3, 3]
        ax.scatter(*p, color=colour(s.color), s=max(8.0, 4000 * s.size.x ** 2), depthshade=False)
        pts.append(p)
    for line in entity.lines:
        T = T_world_frame @ pose_matrix(line.pose)
        p = np.array([[q.x, q.y, q.z] for q in line.points])
        if len(p):
            world = (T[:3, :3] @ p.T).T + T[:3, 3]
            ax.plot(*world.T, color=colour(line.color), linewidth=2.0)
            pts += list(world)
    for a in entity.arrows:
        T = T_world_frame @ pose_matrix(a.pose)
        tip = T[:3, 3] + T[:3, 0] * (a.shaft_length + a.head_length)
        ax.plot(*np.array([T[:3, 3], tip]).T, color=colour(a.color), linewidth=1.5)
    for text in entity.texts:
        p = (T_world_frame @ pose_matrix(text.pose))[:3, 3]
        ax.text(*p, text.text, fontsize=7, ha='center')
    return pts


def draw_scene_figure(scene_path: pathlib.Path, out: pathlib.Path, instants: int = 3) -> pathlib.Path | None:
    """Render ``instants`` moments of the file to ``out`` (the first and last frame that show every entity
    of the run, and evenly between); None if it holds no frames."""
    scene = read_scene(scene_path)
    transforms, entities = scene[TRANSFORMS_TOPIC], scene[ENTITIES_TOPIC]
    if not transforms or not entities:
        return None
    times = [t for t, _ in entities]
    complete = max(len(u.entities) for _, u in entities)      # instants that show everything the run has
    full = [k for k, (_, u) in enumerate(entities) if len(u.entities) == complete]
    chosen = sorted({full[int(round(k))] for k in np.linspace(0, len(full) - 1, instants)})
    fig = plt.figure(figsize=(4.2 * len(chosen), 4.6))
    start = times[0]
    transform_times = [t for t, _ in transforms]
    for n, k in enumerate(chosen, start=1):
        ax = fig.add_subplot(1, len(chosen), n, projection='3d')
        log_time, update = entities[k]
        i = max(bisect.bisect_right(transform_times, log_time) - 1, 0)
        poses = _world_poses(transforms[i][1])
        pts = []
        for entity in update.entities:
            T = poses.get(entity.frame_id)
            if T is not None:
                pts += _draw_entity(ax, entity, T)
        pts = np.array(pts)
        centre, half = (pts.max(0) + pts.min(0)) / 2, float(np.max(pts.max(0) - pts.min(0))) / 2 + 0.05
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(max(0.0, centre[2] - half), max(0.0, centre[2] - half) + 2 * half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=22, azim=-60)
        ax.set_xlabel('x [m]', fontsize=7)
        ax.set_ylabel('y [m]', fontsize=7)
        ax.set_zlabel('z [m]', fontsize=7)
        ax.tick_params(labelsize=6)
        ax.set_title(f't = {(log_time - start) * 1e-9:.1f} s', fontsize=9)
    fig.suptitle(f'{scene_path.name}: the cell as Foxglove draws it (arms, base, object, mechanism, grasp target)',
                 fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
