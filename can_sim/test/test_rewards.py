"""Scripted scenarios: every reward term fires exactly as defined."""

import dataclasses
import math

import can_sim
from can_sim import geometry
from can_sim.controllers import point_mass_reach
import mujoco
import numpy as np
import pytest

PM = can_sim.POINT_MASS_CONFIG


def static_obstacle_config(base=PM):
    # Nominal start (-0.2, 0) and target (0.2, 0); the obstacle rests on the path at (0, 0).
    return dataclasses.replace(
        base, qpos_nominal=(-0.2, 0.0), target_nominal=(0.2, 0.0),
        obstacle=dataclasses.replace(base.obstacle, amplitude_nominal=0.0, offset_nominal=0.0))


def test_obstacle_costs_0_3_per_touching_step_and_does_not_block():
    # Level 0 of this config: obstacle of radius 0.1 fixed at (0, 0) across the path.
    env = can_sim.make_env('point_mass:reach+obstacle', 1, static_obstacle_config())
    env.reset(seed=0, random_level=0.0)
    rec = env.attribute_record('obstacle_0')
    np.testing.assert_allclose(rec.center[0], [0.0, 0.0], atol=1e-12)
    assert rec.radius[0] == pytest.approx(0.1)
    touching = 0
    for _ in range(100):
        r = env.step(np.array([[0.6, 0.0]]))
        p = env.robot_record().end_effector[0]
        expected = -0.3 if np.hypot(*p) < 0.1 + 0.05 else 0.0
        assert r.terms[0, 1] == expected
        assert env.attribute_record('obstacle_0').in_contact[0] == (expected != 0.0)
        touching += expected != 0.0
        if r.terminated[0]:
            break
    assert r.success[0], 'the robot passes through the (non-blocking) obstacle to the target'
    assert touching >= 5


def test_obstacle_at_level_0_stands_still_beside_the_path():
    env = can_sim.make_env('point_mass:reach+obstacle+obstacle', 1)
    env.reset(seed=0, random_level=0.0)
    # Nominal start (-0.1, 0), target (0.1, 0): path along x, normal (0, 1); the two
    # obstacles sit at 1/3 and 2/3 of the path, offset_nominal (0.45 m) on either side.
    for _ in range(60):
        first = env.attribute_record('obstacle_0')
        second = env.attribute_record('obstacle_1')
        np.testing.assert_allclose(first.center[0], [-0.1 + 0.2 / 3, 0.45], atol=1e-12)
        np.testing.assert_allclose(second.center[0], [-0.1 + 0.4 / 3, -0.45], atol=1e-12)
        r = env.step(np.array([[0.6, 0.0]]))
        assert not r.terms[0, 1:].any()
        if r.terminated[0]:
            break
    assert r.success[0]


def test_obstacle_distribution_at_level_1_ignores_the_nominal_values():
    other = dataclasses.replace(PM, obstacle=dataclasses.replace(
        PM.obstacle, offset_nominal=0.0, amplitude_nominal=0.3))
    one = can_sim.make_env('point_mass:reach+obstacle', 32)
    two = can_sim.make_env('point_mass:reach+obstacle', 32, other)
    one.reset(seed=3, random_level=1.0)
    two.reset(seed=3, random_level=1.0)
    np.testing.assert_allclose(one.observe('obstacle_0'), two.observe('obstacle_0'))


def test_obstacle_moves_on_its_documented_path():
    moving = dataclasses.replace(PM, obstacle=dataclasses.replace(
        PM.obstacle, offset_nominal=0.0, amplitude_nominal=0.15))
    env = can_sim.make_env('point_mass:reach+obstacle', 1, moving)
    env.reset(seed=0, random_level=0.0)
    for k in range(1, 40):
        env.step(np.zeros((1, 2)))
        t = 0.02 * k
        rec = env.attribute_record('obstacle_0')
        # Nominal: c0 = midpoint (0, 0), normal (0, 1), A = 0.15, T = 2 s, phase pi / 2.
        np.testing.assert_allclose(rec.center[0], [0.0, 0.15 * math.cos(math.pi * t)],
                                   atol=1e-12)
        np.testing.assert_allclose(rec.velocity[0],
                                   [0.0, -0.15 * math.pi * math.sin(math.pi * t)], atol=1e-12)


def test_articulated_obstacle_contact_is_any_capsule_meeting_the_circle():
    env = can_sim.make_env('articulated:reach+obstacle+obstacle', 16)
    env.reset(seed=4, random_level=1.0)
    data = mujoco.MjData(env.model)
    rng = np.random.default_rng(0)
    contacts = 0
    for _ in range(60):
        r = env.step(rng.uniform(env.action_low, env.action_high, (16, 5)))
        for j, instance in enumerate(('obstacle_0', 'obstacle_1'), start=1):
            rec = env.attribute_record(instance)
            for i in range(16):
                qpos, _, _ = env.mujoco_state(i)
                data.qpos[:] = qpos
                mujoco.mj_kinematics(env.model, data)
                hit = False
                for name in env.geometry.capsule_names:
                    g = data.geom(name)
                    radius, half = env.model.geom(name).size[:2]
                    axis = g.xmat.reshape(3, 3)[:2, 2] * half
                    d = geometry.point_segment_distance(rec.center[i], g.xpos[:2] - axis,
                                                        g.xpos[:2] + axis)
                    hit |= d < rec.radius[i] + radius
                assert rec.in_contact[i] == hit
                assert r.terms[i, j] == (-0.3 if hit else 0.0)
                contacts += hit
    assert contacts > 10


def test_articulated_obstacle_state_has_each_capsules_clearance():
    env = can_sim.make_env('articulated:reach+obstacle', 16)
    env.reset(seed=2, random_level=1.0)
    data = mujoco.MjData(env.model)
    fields = env.state_fields('obstacle_0')
    names = env.geometry.capsule_names
    columns = [fields.index(f'obstacle_clearance_{name}') for name in names]
    for _ in range(20):
        env.step(np.random.default_rng(1).uniform(env.action_low, env.action_high, (16, 5)))
        obs = env.observe('obstacle_0')
        rec = env.attribute_record('obstacle_0')
        for i in range(16):
            qpos, _, _ = env.mujoco_state(i)
            data.qpos[:] = qpos
            mujoco.mj_kinematics(env.model, data)
            for name, column in zip(names, columns):
                g = data.geom(name)
                radius, half = env.model.geom(name).size[:2]
                axis = g.xmat.reshape(3, 3)[:2, 2] * half
                d = geometry.point_segment_distance(rec.center[i], g.xpos[:2] - axis,
                                                    g.xpos[:2] + axis)
                assert obs[i, column] == pytest.approx(d - radius - rec.radius[i], abs=1e-9)
        np.testing.assert_allclose(obs[:, fields.index('obstacle_clearance')],
                                   obs[:, columns].min(axis=1))
    # The point mass has one capsule: its S_i keeps the single clearance.
    assert not any(f.startswith('obstacle_clearance_')
                   for f in can_sim.make_env('point_mass:reach+obstacle', 1)
                   .state_fields('obstacle_0'))


def test_door_costs_0_01_while_touched_blocks_when_closed_and_opens():
    # Level 0: start (-0.1, 0), target (0.1, 0), wall at x = 0.045, doorway y in
    # [-0.15, 0.15]; period 2 s, closed at first (the paper's door), first opening at 0.5 s
    # (half the closed second), then open on [0.5, 1.5) s, closed on [1.5, 2.5) s, ...
    env = can_sim.make_env('point_mass:reach+door', 1)
    env.reset(seed=0, random_level=0.0)
    door = env.attribute_record('door_0')
    assert door.wall_x[0] == pytest.approx(0.045)
    assert (door.opening_low[0], door.opening_high[0]) == pytest.approx((-0.15, 0.15))
    assert not door.open[0] and door.time_to_change[0] == pytest.approx(0.5)
    blocked_x = door.wall_x[0] - 0.5 * door.thickness[0] - 0.05
    touched = 0
    while env.step_count[0] < 24:  # push against the closed panel until t = 0.48 s
        r = env.step(np.array([[1.0, 0.0]]))
        door = env.attribute_record('door_0')
        x = env.robot_record().end_effector[0, 0]
        assert not door.open[0]
        assert x < blocked_x + 0.01, 'the closed panel blocks the robot'
        assert r.terms[0, 1] == (-0.01 if door.in_contact[0] else 0.0)
        assert door.in_contact[0] == (x >= blocked_x - 0.002)
        touched += door.in_contact[0]
    assert touched >= 5
    for _ in range(50):  # the door opens at t = 0.5 s: go through to the target
        r = env.step(point_mass_reach(env.robot_record()))
        if r.terminated[0]:
            break
    assert env.attribute_record('door_0').open[0]
    assert r.success[0] and env.robot_record().end_effector[0, 0] > blocked_x + 0.02
    # Closed again from t = 1.5 s for a second.
    rec = env.attribute_record('door_0')
    tau = np.mod(np.array([1.49, 1.5, 2.49, 2.5]) - rec.phase[0], rec.period[0])
    assert list(tau < rec.open_duration[0]) == [True, False, False, True]


def test_door_time_to_change_follows_the_schedule():
    env = can_sim.make_env('point_mass:reach+door', 8)
    env.reset(seed=2, random_level=1.0)
    for _ in range(120):
        env.step(np.zeros((8, 2)))
        rec = env.attribute_record('door_0')
        tau = np.mod(env.sim_time - rec.phase, rec.period)
        np.testing.assert_array_equal(rec.open, tau < rec.open_duration)
        np.testing.assert_allclose(
            rec.time_to_change, np.where(rec.open, rec.open_duration - tau, rec.period - tau))
        assert (rec.time_to_change > 0).all() and (rec.time_to_change <= rec.period).all()


def test_speed_limit_penalty_closed_form():
    assert can_sim.speed_limit_penalty(1.0, 0.6) == pytest.approx(-0.12)
    assert can_sim.speed_limit_penalty(0.5, 0.6) == 0.0
    np.testing.assert_allclose(can_sim.speed_limit_penalty([2.0, 0.1], [1.5, 0.2]), [-0.15, 0.0])


def test_speed_limit_term_is_minus_0_3_times_the_excess_over_l_of_t():
    # Level 0: L(t) = 0.6 + 0.3 sin(2 pi t / 3). Accelerate along +y at full force.
    env = can_sim.make_env('point_mass:reach+speed_limit', 1)
    env.reset(seed=0, random_level=0.0)
    fired = 0
    for k in range(1, 60):
        r = env.step(np.array([[0.0, 1.0]]))
        t = 0.02 * k
        limit = 0.6 + 0.3 * math.sin(2.0 * math.pi * t / 3.0)
        v_max = np.abs(env.robot_record().joint_velocities[0]).max()
        rec = env.attribute_record('speed_limit_0')
        assert rec.limit[0] == pytest.approx(limit, abs=1e-12)
        assert rec.v_max[0] == v_max
        assert r.terms[0, 1] == pytest.approx(-0.3 * max(v_max - limit, 0.0), abs=1e-12)
        fired += v_max > limit + 0.05
    assert fired >= 5, 'the robot did exceed the limit by a clear margin'


def test_articulated_speed_includes_the_base():
    env = can_sim.make_env('articulated:reach+speed_limit', 4)
    env.reset(seed=0, random_level=1.0)
    env.step(np.tile([0.0, 0.0, 0.0, 0.0, 1.5], (4, 1)))
    robot = env.robot_record()
    speeds = np.concatenate([robot.joint_velocities, robot.base_velocity[:, None]], axis=1)
    np.testing.assert_array_equal(env.attribute_record('speed_limit_0').v_max,
                                  np.abs(speeds).max(axis=1))


def test_force_changes_the_trajectory_but_not_the_reward():
    plain = can_sim.make_env('point_mass:reach', 1)
    pushed = can_sim.make_env('point_mass:reach+force', 1)
    plain.reset(seed=5, random_level=0.0)
    pushed.reset(seed=5, random_level=0.0)
    rec = pushed.attribute_record('force_0')
    assert rec.joint == ('root_x',) and rec.joint_index[0] == 0
    assert rec.force[0] == pytest.approx(0.3)
    np.testing.assert_array_equal(plain.observe('reach'), pushed.observe('reach'))
    for _ in range(20):
        a = plain.step(np.zeros((1, 2)))
        b = pushed.step(np.zeros((1, 2)))
        assert b.terms[0, 1] == 0.0
        assert b.reward[0] == b.terms[0, 0]
        assert a.reward[0] == b.reward[0] == 0.0
    assert plain.robot_record().joint_positions[0, 0] == -0.1  # no force: it stays put
    x = pushed.robot_record().joint_positions[0, 0]
    assert x > -0.1 + 0.01, 'a +0.3 N force on root_x moved the mass toward +x'
    assert pushed.robot_record().joint_velocities[0, 0] > 0.0


def test_force_record_names_the_joint_of_the_action_index():
    env = can_sim.make_env('articulated:reach+force', 64)
    env.reset(seed=1, random_level=1.0)
    rec = env.attribute_record('force_0')
    names = env.geometry.action_joints
    assert all(rec.joint[i] == names[rec.joint_index[i]] for i in range(64))
    assert len(set(rec.joint_index.tolist())) == 5
    assert (np.abs(rec.force) <= np.asarray(env.config.force.force_max)[rec.joint_index]).all()


@pytest.mark.parametrize('robot', ['point_mass', 'articulated'])
def test_reach_terminates_with_success_and_plus_one(robot):
    env = can_sim.make_env(f'{robot}:reach', 1)
    env.reset(seed=0, random_level=0.0)
    from can_sim.controllers import reach_controller
    controller = reach_controller(robot)
    for _ in range(env.config.episode_steps):
        r = env.step(controller(env.robot_record()))
        robot_rec = env.robot_record()
        inside = np.hypot(*(robot_rec.end_effector[0] - robot_rec.target[0])) < 0.1
        assert r.terms[0, 0] == (1.0 if r.success[0] else 0.0)
        if r.terminated[0]:
            break
    assert r.terminated[0] and r.success[0] and not r.truncated[0] and r.reward[0] == 1.0
    assert inside or robot == 'articulated'
    assert env.step_count[0] < env.config.episode_steps


def test_time_limit_truncates_without_terminating():
    env = can_sim.make_env('point_mass:reach', 2)
    env.reset(seed=0, random_level=0.0)
    for k in range(1, PM.episode_steps + 1):
        r = env.step(np.zeros((2, 2)))
        assert not r.terminated.any()
        assert r.truncated.all() == (k == PM.episode_steps)
    assert (env.step_count == 150).all()
    np.testing.assert_allclose(env.sim_time, 3.0)
