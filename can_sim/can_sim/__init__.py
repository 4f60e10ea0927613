"""
Pure-Python simulation core of the CAN stack (no rclpy here).

See docs/core_api.md for the contract. Entry points: :func:`make_env` (a :class:`BatchedEnv`),
:class:`SingleEnv`, :class:`TaskSpec`, :func:`observation_from_records` and the records.

MuJoCo picks its OpenGL backend when it is first imported; unless MUJOCO_GL is set (or a display
is there), this package asks for headless EGL so that offscreen rendering works on servers.
"""

import os

if 'MUJOCO_GL' not in os.environ and not os.environ.get('DISPLAY'):
    os.environ['MUJOCO_GL'] = 'egl'

from can_sim.attributes import speed_limit_penalty  # noqa: E402
from can_sim.config import (  # noqa: E402
    ARTICULATED_CONFIG, default_config, DoorConfig, EnvConfig, ForceConfig, ObstacleConfig,
    POINT_MASS_CONFIG, SpeedLimitConfig)
from can_sim.env import BatchedEnv, make_env, StepResult  # noqa: E402
from can_sim.observations import observation_from_records, state_fields  # noqa: E402
from can_sim.records import (  # noqa: E402
    DoorRecord, ForceDisturbanceRecord, ObstacleRecord, RobotRecord, SpeedLimitRecord)
from can_sim.single import SingleEnv, SingleStepResult  # noqa: E402
from can_sim.task import BASE, KINDS, ROBOTS, TaskSpec  # noqa: E402

__all__ = [
    'ARTICULATED_CONFIG', 'BASE', 'BatchedEnv', 'default_config', 'DoorConfig', 'DoorRecord',
    'EnvConfig', 'ForceConfig', 'ForceDisturbanceRecord', 'KINDS', 'make_env',
    'observation_from_records', 'ObstacleConfig', 'ObstacleRecord', 'POINT_MASS_CONFIG',
    'RobotRecord', 'ROBOTS', 'SingleEnv', 'SingleStepResult', 'SpeedLimitConfig',
    'SpeedLimitRecord', 'speed_limit_penalty', 'state_fields', 'StepResult', 'TaskSpec',
]
