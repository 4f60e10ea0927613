"""
Scripted reach controllers (no learning), for demos, videos and tests.

Both read only the robot record, so they also run on records rebuilt from messages.
"""

from can_sim.robots import robot_geometry
import numpy as np


def point_mass_reach(robot_rec, kp: float = 4.0, kd: float = 1.5) -> np.ndarray:
    """Return the (N, 2) PD force toward the target, clipped to the actuator limits."""
    geom = robot_geometry('point_mass')
    a = kp * (robot_rec.target - robot_rec.end_effector) - kd * robot_rec.joint_velocities
    return np.clip(a, geom.action_low, geom.action_high)


def articulated_reach(robot_rec, kp: float = 3.0, kd: float = 0.3) -> np.ndarray:
    """Return the (N, 5) Jacobian-transpose PD action toward the target, clipped."""
    geom = robot_geometry('articulated')
    q = robot_rec.joint_positions
    theta = np.cumsum(q, axis=1)
    lengths = np.asarray(geom.link_lengths)
    # d(ee)/d(q_i) = sum_{j >= i} l_j (-cos theta_j, -sin theta_j); d(ee)/d(base) = (1, 0).
    jx = -np.cumsum((lengths * np.cos(theta))[:, ::-1], axis=1)[:, ::-1]
    jy = -np.cumsum((lengths * np.sin(theta))[:, ::-1], axis=1)[:, ::-1]
    err = robot_rec.target - robot_rec.end_effector
    tau = kp * (jx * err[:, :1] + jy * err[:, 1:]) - kd * robot_rec.joint_velocities
    f_base = 4.0 * kp * err[:, 0] - 2.0 * robot_rec.base_velocity
    action = np.concatenate([tau, f_base[:, None]], axis=1)
    return np.clip(action, geom.action_low, geom.action_high)


def reach_controller(robot: str):
    """Return the scripted reach controller of ``robot``."""
    return point_mass_reach if robot == 'point_mass' else articulated_reach
