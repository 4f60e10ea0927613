"""tools/reactive_reference.py: a hand-written obstacle compensation on a module's S_i."""

import pathlib
import sys

import numpy as np
from tool_run import run_tool

ROOT = pathlib.Path(__file__).resolve().parents[1]
TOOL = ROOT / 'tools' / 'reactive_reference.py'
sys.path.insert(0, str(ROOT / 'tools'))

import reactive_reference as ref  # noqa: E402, I100


def _state(fields, **values):
    row = np.zeros((1, len(fields)))
    for name, value in values.items():
        row[0, fields.index(name)] = value
    return row


def _fields(robot):
    from can_sim.observations import state_fields
    return list(state_fields('obstacle', robot))


def test_point_mass_push_points_away_and_is_zero_far_out():
    fields = _fields('point_mass')
    # Obstacle centre 0.2 m to the robot's +x, radius 0.1; the robot (radius 0.05) is still:
    # clearance 0.05 m, half of --off 0.1, so half the gain, straight along -x.
    near = _state(fields, obstacle_dx=0.2, obstacle_radius=0.1, obstacle_clearance=0.05)
    push = ref.point_mass_push(fields, near, gain=2.0, off=0.1, horizon=0.3)
    np.testing.assert_allclose(push, [[-1.0, 0.0]], atol=1e-12)
    far = _state(fields, obstacle_dx=0.8, obstacle_radius=0.1, obstacle_clearance=0.65)
    assert not ref.point_mass_push(fields, far, gain=2.0, off=0.1, horizon=0.3).any()
    # Closing in at 1 m/s from 0.35 m of clearance: 0.3 s ahead the gap is 0.05 m.
    moving = _state(fields, obstacle_dx=0.5, obstacle_radius=0.1, obstacle_clearance=0.35,
                    obstacle_vx=-1.0)
    push = ref.point_mass_push(fields, moving, gain=2.0, off=0.1, horizon=0.3)
    np.testing.assert_allclose(push, [[-1.0, 0.0]], atol=1e-9)


def test_articulated_push_moves_the_arm_away_in_joint_space():
    from can_sim.robots import end_effector, robot_geometry
    fields = _fields('articulated')
    high = np.asarray(robot_geometry('articulated').action_high)
    # Arm straight up (every joint 0, base at 0): its end effector at (0, 1). The obstacle
    # (radius 0.1) 0.15 m to the +x of link 2's middle, clearance 0.025 m to that link.
    ee = end_effector(robot_geometry('articulated'), np.zeros((1, 4)), np.zeros(1))[0]
    near = _state(fields, ee_x=ee[0], ee_y=ee[1], obstacle_dx=0.15 - ee[0],
                  obstacle_dy=0.375 - ee[1], obstacle_radius=0.1)
    push = ref.articulated_push(fields, near, gain=2.0, off=0.2, horizon=0.1, high=high)
    assert push[0, 4] < 0.0, push  # the base slides away, to -x
    assert push[0, 0] > 0.0, push  # joint 1 turns the arm toward -x (link along -sin q)
    assert push[0, 2] == push[0, 3] == 0.0  # links 3 and 4 do not move link 2
    far = _state(fields, ee_x=ee[0], ee_y=ee[1], obstacle_dx=0.9, obstacle_dy=-0.5,
                 obstacle_radius=0.1)
    assert not ref.articulated_push(fields, far, gain=2.0, off=0.2, horizon=0.1,
                                    high=high).any()


def run(*args):
    return run_tool(TOOL, *args)


def test_the_cli_compares_three_policies_on_the_same_episodes():
    proc = run('--robot', 'point_mass', '--episodes', '40', '--seed', '3')
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert len(lines) == 4 and 'seed 3' in lines[0]
    shares = [float(line.split('clean ')[1].split(' %')[0]) for line in lines[1:]]
    # The base alone touches the obstacle in most point-mass episodes; the push avoids it.
    assert shares[2] > shares[0] + 20.0, lines


def test_bad_arguments_get_one_line():
    proc = run('--module', 'no/such/module', '--episodes', '4')
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert 'no/such/module' in proc.stderr
    proc = run('--off', '0')
    assert proc.returncode == 2 and '--off > 0' in proc.stderr
