"""
Robot models: MJCF loading, attribute bodies, named accessors and planar kinematics.

=============  =====================================  ========================================
quantity       point_mass                             articulated
=============  =====================================  ========================================
joints         root_x, root_y (slide, m)              joint_1..joint_4 (hinge, rad), base_slide
action         [f_x, f_y], each in [-1, 1] N          [tau_1..tau_4, f_base]: +-1, +-0.6, +-0.3,
                                                      +-0.15 N*m, +-1.5 N
damping        0.5 N*s/m per slide                    0.5, 0.3, 0.15, 0.08 N*m*s/rad; base 2 N*s/m
mass           0.5 kg sphere, radius 0.05 m           base 0.5 kg, links 0.1 kg, 0.25 m long
physics step   0.02 s, 1 substep (Euler, implicit     0.005 s, 4 substeps (Euler, implicit
               damping; contact solref 0.04 s)        damping; default contact solref)
control step   0.02 s                                 0.02 s
arena          [-1, 1]^2 m (joint ranges)             rail x in [-1, 1] m, reach 1 m
target radius  0.1 m                                  0.08 m
episode        150 steps (3 s)                        200 steps (4 s)
level 0 start  mass (-0.1, 0), target (0.1, 0)        q = (0.3, 0.5, 0.5, 0.4), base 0,
                                                      target (-0.55, 0.55) (0.22 m from tip)
level 1 range  mass [-0.9, 0.9]^2, v +-0.5 m/s,       q_1 +-1.3, q_2..4 +-2.2 rad, base +-0.8 m,
               target [-0.8, 0.8]^2                   target x [-1.1, 1.1], y [0.25, 0.9]
=============  =====================================  ========================================

Actions are clipped to the actuator ranges (``ctrlrange``) before they are integrated. Both
worlds are seen from above (no gravity); the robot moves at z = 0. Only the robot's geoms
(contype 1) and the door walls (conaffinity 1) collide, frictionlessly (condim 1); obstacles,
the target and the floor are visual only.

Attribute bodies are added to the robot's MJCF with MjSpec when an env is built, all as mocap
bodies so that every env of a batch can place them on its own through the rollout's control
vector (mjSTATE_MOCAP_POS): ``target``, ``obstacle_<k>`` (a disc) and, per door,
``door_<k>_lower``, ``door_<k>_upper`` and ``door_<k>_panel`` (boxes). An open panel is parked
below the floor (z = -1), out of the robot's plane.
"""

import dataclasses
import functools
import os


from can_sim.config import EnvConfig
from can_sim.geometry import DOOR_HALF_LENGTH
from can_sim.task import TaskSpec
import mujoco
import numpy as np

MODELS_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'models')
"""Directory of the MJCF files."""

PANEL_PARK_Z = -1.0
"""z of an open door panel (below the floor, out of the robot's plane), m."""


@dataclasses.dataclass(frozen=True)
class RobotGeometry:
    """Names and dimensions of a robot, read from its MJCF through named accessors."""

    name: str
    """'point_mass' or 'articulated'."""
    joint_names: tuple[str, ...]
    """RobotState.joint_names."""
    has_base: bool
    """True for the articulated robot (a base slide after the joints in the state)."""
    state_joints: tuple[str, ...]
    """Joints in robot-state order: joint_names, then 'base_slide' when has_base."""
    action_names: tuple[str, ...]
    """Actuator names in action order."""
    action_joints: tuple[str, ...]
    """Joint each actuator drives, in action order."""
    action_low: tuple[float, ...]
    """Lower actuator limits (ctrlrange)."""
    action_high: tuple[float, ...]
    """Upper actuator limits (ctrlrange)."""
    link_lengths: tuple[float, ...]
    """Articulated: length of each link, m; point mass: ()."""
    capsule_names: tuple[str, ...]
    """Robot geoms used for contacts, as capsules: ('pointmass',) or base and links."""
    capsule_radii: tuple[float, ...]
    """Radius of each capsule, m."""
    base_half_length: float
    """Articulated: half-length of the base capsule along x, m; point mass: 0."""

    @property
    def action_dim(self) -> int:
        """Size of the action vector."""
        return len(self.action_names)


def model_path(robot: str) -> str:
    """Path of the robot's MJCF file."""
    return os.path.join(MODELS_DIR, f'{robot}.xml')


@functools.lru_cache(maxsize=None)
def robot_geometry(robot: str) -> RobotGeometry:
    """Read the robot's names and dimensions from its MJCF (cached)."""
    model = mujoco.MjModel.from_xml_path(model_path(robot))
    names = tuple(model.actuator(i).name for i in range(model.nu))
    joints = tuple(model.joint(model.actuator(i).trnid[0]).name for i in range(model.nu))
    low = tuple(float(x) for x in model.actuator_ctrlrange[:, 0])
    high = tuple(float(x) for x in model.actuator_ctrlrange[:, 1])
    if robot == 'point_mass':
        return RobotGeometry(
            name=robot, joint_names=('root_x', 'root_y'), has_base=False,
            state_joints=('root_x', 'root_y'), action_names=names, action_joints=joints,
            action_low=low, action_high=high, link_lengths=(), capsule_names=('pointmass',),
            capsule_radii=(float(model.geom('pointmass').size[0]),), base_half_length=0.0)
    links = tuple(f'link_{i}' for i in range(1, 5))
    lengths = tuple(float(model.body(links[i + 1]).pos[1]) for i in range(3))
    lengths += (float(model.site('tip').pos[1]),)
    return RobotGeometry(
        name=robot, joint_names=tuple(f'joint_{i}' for i in range(1, 5)), has_base=True,
        state_joints=tuple(f'joint_{i}' for i in range(1, 5)) + ('base_slide',),
        action_names=names, action_joints=joints, action_low=low, action_high=high,
        link_lengths=lengths, capsule_names=('base',) + links,
        capsule_radii=tuple(float(model.geom(n).size[0]) for n in ('base',) + links),
        base_half_length=float(model.geom('base').size[1]))


def capsules(geom: RobotGeometry, joint_positions: np.ndarray,
             base_position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the end points ``(a, b)``, each (N, S, 2), of the robot's capsules.

    Radii are ``geom.capsule_radii``. Articulated: the base capsule, then link i from joint i
    to joint i + 1 (the last ends at the tip). Link i points along (-sin theta_i, cos theta_i),
    theta_i = q_1 + ... + q_i.
    """
    if not geom.has_base:
        p = joint_positions[:, None, :]
        return p, p
    theta = np.cumsum(joint_positions, axis=1)
    step = np.stack([-np.sin(theta), np.cos(theta)], axis=-1) * np.asarray(geom.link_lengths)[
        None, :, None]
    n = joint_positions.shape[0]
    root = np.zeros((n, 1, 2))
    root[:, 0, 0] = base_position
    points = np.concatenate([root, root + np.cumsum(step, axis=1)], axis=1)
    half = np.array([geom.base_half_length, 0.0])
    a = np.concatenate([root - half, points[:, :-1]], axis=1)
    b = np.concatenate([root + half, points[:, 1:]], axis=1)
    return a, b


def end_effector(geom: RobotGeometry, joint_positions: np.ndarray,
                 base_position: np.ndarray) -> np.ndarray:
    """Return the (N, 2) world position of the tip site (the point mass: its centre)."""
    if not geom.has_base:
        return joint_positions.copy()
    theta = np.cumsum(joint_positions, axis=1)
    lengths = np.asarray(geom.link_lengths)
    x = base_position - (lengths * np.sin(theta)).sum(axis=1)
    y = (lengths * np.cos(theta)).sum(axis=1)
    return np.stack([x, y], axis=1)


def build_model(spec: TaskSpec, config: EnvConfig) -> mujoco.MjModel:
    """Compile the robot's MJCF plus the attribute bodies of ``spec`` (see module docstring)."""
    mj = mujoco.MjSpec.from_file(model_path(spec.robot))
    mj.option.timestep = config.timestep
    world = mj.worldbody
    target = world.add_body(name='target', mocap=True, pos=list(config.target_nominal) + [-0.05])
    target.add_geom(name='target', type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                    size=[config.target_radius, 0.004, 0], rgba=[0.2, 0.8, 0.2, 0.5],
                    contype=0, conaffinity=0)
    # Door contacts: MuJoCo's default time constant, but never under 2 physics steps.
    solref = [max(0.02, 2.0 * config.timestep), 1.0]
    k_obstacle = k_door = 0
    for kind in spec.kinds:
        if kind == 'obstacle':
            name = f'obstacle_{k_obstacle}'
            k_obstacle += 1
            body = world.add_body(name=name, mocap=True, pos=[0, 0, -0.03])
            body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                          size=[config.obstacle.radius_nominal, 0.02, 0],
                          rgba=[0.9, 0.2, 0.2, 0.6], contype=0, conaffinity=0)
        elif kind == 'door':
            door = config.door
            for part, half in (('lower', DOOR_HALF_LENGTH), ('upper', DOOR_HALF_LENGTH),
                               ('panel', 0.5 * door.opening_width)):
                name = f'door_{k_door}_{part}'
                body = world.add_body(name=name, mocap=True, pos=[0, 0, PANEL_PARK_Z])
                rgba = [0.6, 0.4, 0.2, 1] if part == 'panel' else [0.35, 0.35, 0.35, 1]
                body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX,
                              size=[0.5 * door.thickness, half, 0.06], rgba=rgba,
                              contype=0, conaffinity=1, condim=1, solref=solref)
            k_door += 1
    return mj.compile()
