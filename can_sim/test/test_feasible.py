"""Every drawn episode is feasible (issue 12): each attribute's necessary condition holds."""

import can_sim
from can_sim import attributes as attrs
import numpy as np
import pytest

N = 600


@pytest.mark.parametrize('robot', ['point_mass', 'articulated'])
def test_obstacle_episodes_start_clear_and_leave_the_target_free(robot):
    env = can_sim.make_env(f'{robot}:reach+obstacle', N)
    env.reset(seed=3, random_level=1.0)
    assert env.infeasible_draws['obstacle_0'] > 0, 'level 1 draws some infeasible obstacles'
    cfg = env.config.obstacle
    obs = env.observe('obstacle_0')
    clearance = obs[:, env.state_fields('obstacle_0').index('obstacle_clearance')]
    assert (clearance >= cfg.start_margin).all()
    obstacle = env.attributes[0]
    # The robot where it starts stays clear of the moving obstacle during the start window.
    from can_sim import geometry
    from can_sim.robots import capsules
    rec = env.robot_record()
    cap_a, cap_b = capsules(env.geometry, rec.joint_positions, rec.base_position)
    radii = np.asarray(env.geometry.capsule_radii)
    steps = int(round(cfg.start_window / env.control_dt))
    for _ in range(steps):
        env.step(np.zeros((N, env.action_dim)))
        centre = env.attribute_record('obstacle_0').center
        gap = geometry.point_segment_distance(centre[:, None, :], cap_a, cap_b) - radii
        assert (gap.min(axis=1) - obstacle.radius >= cfg.start_margin - 1e-9).all()
    times = np.arange(env.config.episode_steps + 1) * env.control_dt
    centers = obstacle.centers(np.arange(N), times)
    target = env.robot_record().target
    r_tip = env.geometry.capsule_radii[-1]
    need = obstacle.radius + r_tip - env.config.target_radius
    d = np.linalg.norm(centers - target[:, None, :], axis=-1)
    assert (d.max(axis=1) > need).all()


def test_an_obstacle_on_the_robot_or_over_the_target_is_infeasible():
    env = can_sim.make_env('point_mass:reach+obstacle', 3)
    env.reset(seed=0, random_level=1.0)
    obstacle = env.attributes[0]
    idx = np.arange(3)
    ee = np.array([[0.0, 0.0]] * 3)
    target = np.array([[0.6, 0.0]] * 3)
    obstacle.c0[:] = [[0.0, 0.05], [0.6, 0.0], [0.3, 0.4]]  # on the robot, on the target, aside
    obstacle.amplitude[:] = 0.0
    obstacle.radius[:] = 0.12
    caps = ee[:, None, :]
    ctx = attrs.ResetContext(idx, np.ones(3), ee, target, np.zeros((3, 2)), caps, caps,
                             np.zeros((3, 2)))
    assert obstacle.feasible(ctx).tolist() == [False, False, True]


@pytest.mark.parametrize('robot', ['point_mass', 'articulated'])
def test_doors_are_closed_at_first_and_open_in_a_usable_slot(robot):
    env = can_sim.make_env(f'{robot}:reach+door', N)
    env.reset(seed=4, random_level=1.0)
    door = env.attribute_record('door_0')
    assert not door.open.any(), 'the paper: closed at first'
    closed = (1.0 - env.config.door.open_fraction) * door.period
    assert (door.phase > 0.0).all() and (door.phase <= closed + 1e-12).all()
    np.testing.assert_allclose(door.time_to_change, door.phase)


def test_articulated_door_out_of_reach_through_the_doorway_is_infeasible():
    env = can_sim.make_env('articulated:reach+door', N)
    env.reset(seed=5, random_level=1.0)
    assert env.infeasible_draws['door_0'] > 0
    assert env.feasibility_checks['door_0'] == N + env.infeasible_draws['door_0']


@pytest.mark.parametrize('robot', ['point_mass', 'articulated'])
def test_speed_limit_episodes_start_below_the_limit(robot):
    env = can_sim.make_env(f'{robot}:reach+speed_limit', N)
    env.reset(seed=6, random_level=1.0)
    rec = env.attribute_record('speed_limit_0')
    assert (rec.v_max <= env.config.speed_limit.start_fraction * rec.limit + 1e-12).all()


def test_level_zero_is_the_nominal_episode_and_unchanged_by_the_checks():
    for task in ('point_mass:reach+obstacle+door+speed_limit+force',
                 'articulated:reach+obstacle+door+speed_limit+force'):
        a = can_sim.make_env(task, 4)
        b = can_sim.make_env(task, 4)
        a.reset(seed=1, random_level=0.0)
        for attribute in b.attributes:
            attribute.feasible = lambda ctx: np.zeros(len(ctx.idx), bool)
        b.reset(seed=1, random_level=0.0)  # level 0 is never redrawn
        for inst in a.instances:
            np.testing.assert_array_equal(a.observe(inst), b.observe(inst))


def test_feasible_draws_are_unchanged_where_nothing_was_rejected():
    # With every check accepting, the env draws exactly what 0.2 drew for the seed.
    task = 'point_mass:reach+obstacle'
    a = can_sim.make_env(task, 64)
    b = can_sim.make_env(task, 64)
    for attribute in b.attributes:
        attribute.feasible = lambda ctx: np.ones(len(ctx.idx), bool)
    a.reset(seed=9, random_level=1.0)
    b.reset(seed=9, random_level=1.0)
    ok = a.attribute_record('obstacle_0').center == b.attribute_record('obstacle_0').center
    # Episodes redrawn in `a` differ; the others are the same draw.
    assert ok.all(axis=1).mean() > 0.8
