"""config/robots/*.urdf visuals: a primitive with a colour on every link with a segment, drawn from
the link's joint origin to the next joint's origin at any configuration (pinocchio + coal)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import coal
import numpy as np
import pinocchio as pin
import pytest
from conftest import CONFIG

URDFS = sorted((CONFIG / 'robots').glob('*.urdf'))
SEEDS = [0, 1, 2]
TOL = 1e-9  # [m]
COLOUR_TOL = 1e-6  # pinocchio keeps meshColor as float32


class Robot:
    """One URDF: its XML (links, child joint origins) and pinocchio's model and VISUAL geometry."""

    def __init__(self, path) -> None:
        self.path = path
        self.root = ET.parse(path).getroot()
        self.visuals = {link.get('name'): link.findall('visual') for link in self.root.findall('link')}
        # link -> [(child link, origin xyz in the link frame)]
        self.children: dict[str, list[tuple[str, np.ndarray]]] = {name: [] for name in self.visuals}
        for joint in self.root.findall('joint'):
            origin = joint.find('origin')
            xyz_text = origin.get('xyz', '0 0 0') if origin is not None else '0 0 0'
            xyz = np.array([float(v) for v in xyz_text.split()])
            self.children[joint.find('parent').get('link')].append((joint.find('child').get('link'), xyz))
        self.model, self.geom = pin.buildModelsFromUrdf(str(path), geometry_types=pin.GeometryType.VISUAL)
        self.data = self.model.createData()
        self.geom_data = pin.GeometryData(self.geom)

    def segments(self, link: str) -> list[str]:
        """Child links whose joint origin is not at the link's own origin."""
        return [child for child, xyz in self.children[link] if np.linalg.norm(xyz) > 0.0]

    def link_of(self, geom: pin.GeometryObject) -> str:
        return self.model.frames[geom.parentFrame].name

    def place(self, q: np.ndarray) -> None:
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        pin.updateGeometryPlacements(self.model, self.data, self.geom, self.geom_data)

    def frame(self, link: str) -> pin.SE3:
        return self.data.oMf[self.model.getFrameId(link, pin.FrameType.BODY)]

    def random_q(self, rng: np.random.Generator) -> np.ndarray:
        """Uniform within the limits for 1-DOF joints; a random planar move for the mobile base."""
        if self.model.nq == self.model.nv:
            return rng.uniform(self.model.lowerPositionLimit, self.model.upperPositionLimit)
        return pin.integrate(self.model, pin.neutral(self.model), rng.uniform(-np.pi, np.pi, self.model.nv))


@pytest.fixture(scope='module', params=URDFS, ids=[p.stem for p in URDFS])
def robot(request) -> Robot:
    return Robot(request.param)


def half_length(shape) -> float:
    """Half the extent along the shape's own z axis (a cylinder's axis; a box's z side)."""
    return shape.halfLength if isinstance(shape, coal.Cylinder) else shape.halfSide[2]


def end_faces(robot: Robot, index: int) -> tuple[np.ndarray, np.ndarray]:
    """World positions of the centres of a cylinder's (or box's) bottom (-z) and top (+z) faces."""
    half = half_length(robot.geom.geometryObjects[index].geometry)
    M = robot.geom_data.oMg[index]
    return M.act(np.array([0.0, 0.0, -half])), M.act(np.array([0.0, 0.0, half]))


def test_the_four_urdfs_are_checked() -> None:
    """The glob finds the shipped URDFs (an empty parametrisation would pass silently)."""
    assert {p.name for p in URDFS} >= {'lwr4.urdf', 'pa10_7c.urdf', 'pa10_7c_set_b.urdf', 'xr4000.urdf'}


def test_every_link_with_a_segment_has_a_visual(robot: Robot) -> None:
    """A link with a non-zero-length segment to a child joint has a <visual>; pinocchio loads one
    geometry object per <visual>, on that link's frame."""
    missing = [link for link, visuals in robot.visuals.items() if robot.segments(link) and not visuals]
    assert not missing, f'{robot.path.name}: links with a segment but no <visual>: {missing}'
    assert robot.geom.ngeoms == sum(len(v) for v in robot.visuals.values())
    per_link = {link: 0 for link in robot.visuals}
    for geom in robot.geom.geometryObjects:
        per_link[robot.link_of(geom)] += 1
    assert per_link == {link: len(v) for link, v in robot.visuals.items()}


def test_visuals_are_primitives_with_a_colour(robot: Robot) -> None:
    """Every visual is a Cylinder or Box with positive dimensions, a named material and an rgba
    colour in [0, 1] (not transparent), and pinocchio reads that colour."""
    for geom in robot.geom.geometryObjects:
        shape = geom.geometry
        assert isinstance(shape, (coal.Cylinder, coal.Box)), f'{geom.name}: {type(shape).__name__}'
        dims = [shape.radius, shape.halfLength] if isinstance(shape, coal.Cylinder) else list(shape.halfSide)
        assert min(dims) > 0.0, f'{geom.name}: {dims}'
    for link, visuals in robot.visuals.items():
        geoms = [g for g in robot.geom.geometryObjects if robot.link_of(g) == link]
        for visual, geom in zip(visuals, geoms):
            material = visual.find('material')
            assert material is not None and material.get('name'), f'{link}: no named <material>'
            rgba = np.array([float(v) for v in material.find('color').get('rgba').split()])
            assert rgba.shape == (4,) and np.all((rgba >= 0.0) & (rgba <= 1.0)) and rgba[3] > 0.0, (link, rgba)
            np.testing.assert_allclose(geom.meshColor, rgba, atol=COLOUR_TOL)


@pytest.mark.parametrize('seed', SEEDS)
def test_cylinders_follow_the_kinematics(robot: Robot, seed: int) -> None:
    """At a seeded random configuration, a cylinder's (or box's) bottom face is at its link's joint
    origin and its top face at a child joint's origin; on a link without a segment (the flange) it
    is a disk whose top face is the link frame, along its z axis."""
    robot.place(robot.random_q(np.random.default_rng(seed)))
    for index, geom in enumerate(robot.geom.geometryObjects):
        link = robot.link_of(geom)
        bottom, top = end_faces(robot, index)
        origin = robot.frame(link)
        ends = [robot.frame(child).translation for child in robot.segments(link)]
        if ends:
            np.testing.assert_allclose(bottom, origin.translation, atol=TOL, err_msg=geom.name)
            assert min(np.linalg.norm(top - end) for end in ends) < TOL, f'{geom.name}: top {top}, ends {ends}'
        else:
            length = 2 * half_length(geom.geometry)
            np.testing.assert_allclose(top, origin.translation, atol=TOL, err_msg=geom.name)
            np.testing.assert_allclose(bottom, origin.act(np.array([0.0, 0.0, -length])), atol=TOL,
                                       err_msg=geom.name)


def test_the_drawing_ends_at_the_tool_frame(robot: Robot) -> None:
    """At q = 0 the highest point drawn is the flange (arms) or the arm mount (base), e.g. the LWR's
    z = 1.1785: nothing sticks out past the frame a tool or an arm is bolted to."""
    robot.place(pin.neutral(robot.model))
    leaves = [link for link, children in robot.children.items() if not children]
    tool_z = max(robot.frame(link).translation[2] for link in leaves)
    top_z = max(max(b[2], t[2]) for b, t in (end_faces(robot, i) for i in range(robot.geom.ngeoms)))
    assert top_z == pytest.approx(tool_z, abs=TOL)
    if robot.path.name == 'lwr4.urdf':
        assert tool_z == pytest.approx(1.1785, abs=TOL)
