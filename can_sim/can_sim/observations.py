"""
Minimal state vectors S_i as pure functions of records (docs/core_api.md).

S_i = robot features + the features of attribute i. The base S_0 (``'reach'``) adds the target;
no add-on S_i contains the target. Columns (units m, rad, s, per second):

=============  ==============================================================================
part           columns
=============  ==============================================================================
robot (pm)     root_x, root_y, root_x_vel, root_y_vel
robot (art.)   joint_1..joint_4, joint_1_vel..joint_4_vel, base_x, base_vel, ee_x, ee_y
reach          target_x, target_y, target_dx, target_dy (target - end effector)
obstacle       obstacle_dx, obstacle_dy (centre - end effector), obstacle_vx, obstacle_vy,
               obstacle_radius, obstacle_clearance (least robot-to-circle gap, < 0 overlapping)
door           door_dx (wall_x - ee_x), door_low_dy, door_high_dy (opening edges - ee_y),
               door_thickness, door_open (0/1), door_time_to_change,
               door_clearance (least robot-to-blocking-box gap)
(art.)         obstacle and door add <kind>_clearance_<capsule> for every capsule (base,
               link_1..link_4): which part of the robot is close, not only how close
speed_limit    limit, v_max, limit_margin (limit - v_max)
force          force_joint_<joint> one-hot over the action vector, force
=============  ==============================================================================

Every quantity is O(1) in the default configurations. The functions are written so that the
value of each env does not depend on the batch size: a ROS node that rebuilds records from
messages (``Record.from_single``) gets S_i bit for bit.
"""

from typing import Optional

from can_sim import geometry
from can_sim.records import (AttributeRecord, DoorRecord, ForceDisturbanceRecord, ObstacleRecord,
                             RobotRecord, SpeedLimitRecord)
from can_sim.robots import capsules, robot_geometry
from can_sim.task import BASE
import numpy as np

_KIND_FIELDS = {
    BASE: ('target_x', 'target_y', 'target_dx', 'target_dy'),
    'obstacle': ('obstacle_dx', 'obstacle_dy', 'obstacle_vx', 'obstacle_vy', 'obstacle_radius',
                 'obstacle_clearance'),
    'door': ('door_dx', 'door_low_dy', 'door_high_dy', 'door_thickness', 'door_open',
             'door_time_to_change', 'door_clearance'),
    'speed_limit': ('limit', 'v_max', 'limit_margin'),
}


def robot_fields(robot: str) -> tuple[str, ...]:
    """Column names of the robot part of every S_i."""
    geom = robot_geometry(robot)
    names = geom.joint_names + tuple(f'{j}_vel' for j in geom.joint_names)
    if geom.has_base:
        names += ('base_x', 'base_vel', 'ee_x', 'ee_y')
    return names


def state_fields(kind: str, robot: str) -> tuple[str, ...]:
    """Column names of S_i for an attribute of ``kind`` ('reach' for S_0) on ``robot``."""
    if kind == 'force':
        extra = tuple(f'force_joint_{j}' for j in robot_geometry(robot).action_joints)
        extra += ('force',)
    elif kind in _KIND_FIELDS:
        extra = _KIND_FIELDS[kind]
        names = robot_geometry(robot).capsule_names
        if kind in ('obstacle', 'door') and len(names) > 1:
            extra += tuple(f'{kind}_clearance_{name}' for name in names)
    else:
        raise ValueError(f'unknown attribute kind {kind!r}')
    return robot_fields(robot) + extra


def robot_features(robot_rec: RobotRecord) -> np.ndarray:
    """(N, d_robot) robot part of S_i."""
    parts = [robot_rec.joint_positions, robot_rec.joint_velocities]
    if robot_geometry(robot_rec.robot).has_base:
        parts += [robot_rec.base_position[:, None], robot_rec.base_velocity[:, None],
                  robot_rec.end_effector]
    return np.concatenate(parts, axis=1).astype(np.float64)


def observation_from_records(kind: str, robot_rec: RobotRecord,
                             attr_rec: Optional[AttributeRecord] = None) -> np.ndarray:
    """
    S_i (N, d_i) of an attribute of ``kind`` from the robot record and its own record.

    ``kind`` is 'reach' (``attr_rec`` unused: the target is in the robot record), 'obstacle',
    'door', 'speed_limit' or 'force'. Columns are :func:`state_fields` (kind, robot).
    """
    base = robot_features(robot_rec)
    ee = robot_rec.end_effector
    if kind == BASE:
        extra = [robot_rec.target, robot_rec.target - ee]
        return np.concatenate([base] + extra, axis=1)
    if attr_rec is None:
        raise ValueError(f'observation of {kind!r} needs its attribute record')
    geom = robot_geometry(robot_rec.robot)
    a, b = capsules(geom, robot_rec.joint_positions, robot_rec.base_position)
    radii = np.asarray(geom.capsule_radii)
    if kind == 'obstacle':
        assert isinstance(attr_rec, ObstacleRecord)
        c = attr_rec.center
        d = geometry.point_segment_distance(c[:, None, :], a, b) - radii
        per_capsule = d - attr_rec.radius[:, None]
        clearance = per_capsule.min(axis=1)
        extra = [c - ee, attr_rec.velocity, attr_rec.radius[:, None], clearance[:, None]]
        if len(radii) > 1:
            extra.append(per_capsule)
    elif kind == 'door':
        assert isinstance(attr_rec, DoorRecord)
        d = geometry.door_distance(a, b, attr_rec.wall_x, attr_rec.thickness,
                                   attr_rec.opening_low, attr_rec.opening_high, attr_rec.open)
        per_capsule = d - radii
        clearance = per_capsule.min(axis=1)
        cols = [attr_rec.wall_x - ee[:, 0], attr_rec.opening_low - ee[:, 1],
                attr_rec.opening_high - ee[:, 1], attr_rec.thickness,
                attr_rec.open.astype(np.float64), attr_rec.time_to_change, clearance]
        extra = [np.stack(cols, axis=1)]
        if len(radii) > 1:
            extra.append(per_capsule)
    elif kind == 'speed_limit':
        assert isinstance(attr_rec, SpeedLimitRecord)
        cols = [attr_rec.limit, attr_rec.v_max, attr_rec.limit - attr_rec.v_max]
        extra = [np.stack(cols, axis=1)]
    elif kind == 'force':
        assert isinstance(attr_rec, ForceDisturbanceRecord)
        onehot = np.zeros((len(attr_rec.force), geom.action_dim))
        onehot[np.arange(len(attr_rec.force)), attr_rec.joint_index] = 1.0
        extra = [onehot, attr_rec.force[:, None]]
    else:
        raise ValueError(f'unknown attribute kind {kind!r}')
    return np.concatenate([base] + extra, axis=1)
