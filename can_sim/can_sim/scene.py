"""
The scene of one environment as plain shapes, for visualisers (no rclpy).

:func:`scene_of` turns the simulator's records into what RViz and Foxglove draw: the target
zone, the robot (the point mass as a sphere; the articulated robot's base as a box and its
links as a line strip as wide as the capsules), each obstacle with its radius, the door's walls
and panel (coloured by its state, with a label), the speed limit as text and the force
disturbance as an arrow, plus the joint state and the end effector's pose. sim_node turns the
shapes into visualization_msgs/Marker messages one to one. All positions are in the frame
``world`` (MuJoCo's world frame: x, y the plane the robot moves in, z up), metres.
"""

import dataclasses
import math

from can_sim.env import BatchedEnv
from can_sim.geometry import DOOR_HALF_LENGTH
from can_sim.robots import capsules
import numpy as np

Vec3 = tuple[float, float, float]
RGBA = tuple[float, float, float, float]

SPHERE, CYLINDER, CUBE, LINE_STRIP, ARROW, TEXT = (
    'sphere', 'cylinder', 'cube', 'line_strip', 'arrow', 'text')
"""Shape kinds (visualization_msgs/Marker types of the same names)."""

HEIGHT = 0.05
"""Height given to the flat things (target, obstacles, walls), m."""
FORCE_ARROW_M_PER_UNIT = 0.5
"""Arrow length per N (or N*m) of force disturbance, m."""


@dataclasses.dataclass(frozen=True)
class Shape:
    """One drawable thing; (namespace, index) names it across frames."""

    namespace: str
    """What it belongs to: 'target', 'robot', or the attribute instance ('obstacle_0', ...)."""
    index: int
    """Index within the namespace."""
    kind: str
    """SPHERE, CYLINDER, CUBE, LINE_STRIP, ARROW or TEXT."""
    position: Vec3 = (0.0, 0.0, 0.0)
    """Centre (TEXT: anchor), world frame, m."""
    scale: Vec3 = (1.0, 1.0, 1.0)
    """Size along x, y, z (LINE_STRIP: x is the width; ARROW: shaft and head diameters, head
    length; TEXT: z is the letter height), m."""
    rgba: RGBA = (1.0, 1.0, 1.0, 1.0)
    """Colour and opacity, each in [0, 1]."""
    points: tuple[Vec3, ...] = ()
    """LINE_STRIP: the vertices; ARROW: tail and head."""
    text: str = ''
    """TEXT: what it says."""


@dataclasses.dataclass(frozen=True)
class Scene:
    """Everything a visualiser needs of one step."""

    shapes: tuple[Shape, ...]
    joint_names: tuple[str, ...]
    """Joints in robot-state order, names from the MJCF (point mass: root_x, root_y)."""
    joint_positions: tuple[float, ...]
    """m or rad."""
    joint_velocities: tuple[float, ...]
    """m/s or rad/s."""
    end_effector: Vec3
    """Tip (point mass: the mass) position, world frame, m."""
    end_effector_yaw: float
    """Heading of the tip about z, rad (the last link's direction; point mass: 0)."""


def _color(name: str) -> RGBA:
    return {'target': (0.2, 0.7, 0.3, 0.4), 'robot': (0.2, 0.4, 0.8, 1.0),
            'base': (0.3, 0.3, 0.3, 1.0), 'obstacle': (0.85, 0.2, 0.2, 0.6),
            'contact': (1.0, 0.0, 0.0, 0.9), 'wall': (0.35, 0.35, 0.35, 1.0),
            'closed': (0.55, 0.35, 0.15, 1.0), 'open': (0.2, 0.7, 0.3, 0.15),
            'text': (0.1, 0.1, 0.1, 1.0), 'over': (0.85, 0.1, 0.1, 1.0),
            'force': (0.9, 0.55, 0.0, 1.0)}[name]


def scene_of(env: BatchedEnv, i: int = 0) -> Scene:
    """Return the scene of env ``i`` at its current step."""
    robot = env.robot_record()
    geom = env.geometry
    target, diameter = robot.target[i], 2 * float(robot.target_radius[i])
    shapes = [Shape('target', 0, CYLINDER, (float(target[0]), float(target[1]), 0.0),
                    (diameter, diameter, 0.01), _color('target'))]
    a, b = capsules(geom, robot.joint_positions[i:i + 1], robot.base_position[i:i + 1])
    a, b = a[0], b[0]
    joints = [float(x) for x in robot.joint_positions[i]]
    velocities = [float(x) for x in robot.joint_velocities[i]]
    if geom.has_base:
        radius = geom.capsule_radii[0]
        shapes.append(Shape('robot', 0, CUBE, (float((a[0][0] + b[0][0]) / 2), 0.0, 0.0),
                            (float(b[0][0] - a[0][0]) + 2 * radius, 2 * radius, 2 * radius),
                            _color('base')))
        points = tuple((float(p[0]), float(p[1]), 0.0) for p in [a[1], *b[1:]])
        shapes.append(Shape('robot', 1, LINE_STRIP, scale=(2 * geom.capsule_radii[1], 0, 0),
                            rgba=_color('robot'), points=points))
        theta = float(np.sum(robot.joint_positions[i]))
        yaw = theta + math.pi / 2  # link i points along (-sin theta_i, cos theta_i)
        joints.append(float(robot.base_position[i]))
        velocities.append(float(robot.base_velocity[i]))
    else:
        shapes.append(Shape('robot', 0, SPHERE, (float(a[0][0]), float(a[0][1]), 0.0),
                            (2 * geom.capsule_radii[0],) * 3, _color('robot')))
        yaw = 0.0
    for attribute in env.attributes:
        shapes.extend(_attribute_shapes(env, attribute, i, a, b))
    ee = robot.end_effector[i]
    return Scene(tuple(shapes), tuple(geom.state_joints), tuple(joints), tuple(velocities),
                 (float(ee[0]), float(ee[1]), 0.0), yaw)


def _attribute_shapes(env: BatchedEnv, attribute, i: int, a: np.ndarray, b: np.ndarray):
    name = attribute.instance
    rec = env.attribute_record(name)
    if attribute.kind == 'obstacle':
        c, r = rec.center[i], float(rec.radius[i])
        yield Shape(name, 0, CYLINDER, (float(c[0]), float(c[1]), 0.0), (2 * r, 2 * r, HEIGHT),
                    _color('contact' if rec.in_contact[i] else 'obstacle'))
    elif attribute.kind == 'door':
        t, lo, hi, wx = (float(rec.thickness[i]), float(rec.opening_low[i]),
                         float(rec.opening_high[i]), float(rec.wall_x[i]))
        for k, (y0, y1) in enumerate([(lo - 2 * DOOR_HALF_LENGTH, lo),
                                      (hi, hi + 2 * DOOR_HALF_LENGTH)]):
            yield Shape(name, k, CUBE, (wx, (y0 + y1) / 2, 0.0), (t, y1 - y0, HEIGHT),
                        _color('wall'))
        is_open = bool(rec.open[i])
        yield Shape(name, 2, CUBE, (wx, (lo + hi) / 2, 0.0), (t, hi - lo, HEIGHT),
                    _color('open' if is_open else 'closed'))
        yield Shape(name, 3, TEXT, (wx, hi + 2 * DOOR_HALF_LENGTH + 0.08, 0.1),
                    (0.0, 0.0, 0.07), _color('text'),
                    text=f"{name} {'open' if is_open else 'closed'}, changes in "
                         f'{float(rec.time_to_change[i]):.2f} s')
    elif attribute.kind == 'speed_limit':
        limit, v = float(rec.limit[i]), float(rec.v_max[i])
        yield Shape(name, 0, TEXT, (0.0, -0.25 if env.geometry.has_base else 1.05, 0.1),
                    (0.0, 0.0, 0.07), _color('over' if v > limit else 'text'),
                    text=f'speed limit {limit:.2f}, fastest joint {v:.2f}')
    elif attribute.kind == 'force':
        index, force = int(rec.joint_index[i]), float(rec.force[i])
        tail, direction = _force_anchor(env, index, a, b, i)
        length = FORCE_ARROW_M_PER_UNIT * force
        head = (tail[0] + length * direction[0], tail[1] + length * direction[1], 0.0)
        yield Shape(name, 0, ARROW, scale=(0.02, 0.04, 0.04), rgba=_color('force'),
                    points=((tail[0], tail[1], 0.0), head))
        yield Shape(name, 1, TEXT, (head[0], head[1] + 0.06, 0.1), (0.0, 0.0, 0.06),
                    _color('force'), text=f'{force:+.2f} on {rec.joint[i]}')


def _force_anchor(env: BatchedEnv, index: int, a: np.ndarray, b: np.ndarray, i: int):
    """Where the force acts and along which unit direction a positive force pushes."""
    joint = env.geometry.action_joints[index]
    if not env.geometry.has_base:  # root_x / root_y: the mass, along x or y
        return (float(a[0][0]), float(a[0][1])), ((1.0, 0.0) if joint == 'root_x' else (0.0, 1.0))
    if joint == 'base_slide':
        return (float((a[0][0] + b[0][0]) / 2), 0.0), (1.0, 0.0)
    k = env.geometry.joint_names.index(joint)  # hinge k: at link k's start, across the link
    start, end = a[1 + k], b[1 + k]
    d = end - start
    n = float(np.hypot(*d)) or 1.0
    return (float(end[0]), float(end[1])), (-float(d[1]) / n, float(d[0]) / n)
