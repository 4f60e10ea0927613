"""The compensation gate g_i(s_i) (can_policy.model.gate) and the trainer's timeout penalty."""

from can_policy.model.gate import default_gate, DEFAULT_GATES, gate_values
from can_policy.model.inference import NumpyModule
from can_policy.model.modules import AttributeModule
from can_policy.model.spec import ModuleSpec
from can_policy.rl.rollout import training_step_reward
import numpy as np
import pytest

OBSTACLE_FIELDS = ('root_x', 'root_y', 'root_x_vel', 'root_y_vel', 'obstacle_dx',
                   'obstacle_dy', 'obstacle_vx', 'obstacle_vy', 'obstacle_radius',
                   'obstacle_clearance')
DOOR_FIELDS = ('root_x', 'root_y', 'root_x_vel', 'root_y_vel', 'door_dx', 'door_low_dy',
               'door_high_dy', 'door_thickness', 'door_open', 'door_time_to_change',
               'door_clearance')
SPEED_FIELDS = ('root_x', 'root_y', 'root_x_vel', 'root_y_vel', 'limit', 'v_max',
                'limit_margin')


def _spec(kind, fields, gate):
    return ModuleSpec(name=f'pm_{kind}', role='attribute', robot='point_mass', kind=kind,
                      state_fields=fields, action_dim=2, action_low=(-1.0, -1.0),
                      action_high=(1.0, 1.0), gate=gate)


def test_obstacle_gate_ramps_from_off_to_on():
    spec = _spec('obstacle', OBSTACLE_FIELDS, (0.45, 0.1))
    state = np.zeros((5, len(OBSTACLE_FIELDS)))
    state[:, -1] = [1.0, 0.45, 0.275, 0.1, -0.05]
    np.testing.assert_allclose(gate_values(spec, state), [0.0, 0.0, 0.5, 1.0, 1.0])


def test_door_gate_reads_the_schedule():
    spec = _spec('door', DOOR_FIELDS, (0.5, 0.15, 0.1, 0.03))
    state = np.zeros((4, len(DOOR_FIELDS)))
    # closed, 0.325 m away: half on; open and closing in 0.5 s: same; open for 1.3 s more at
    # 0.325 m: off (only the walls' narrow gate); open for long, 0.065 m from a wall: half on.
    state[:, -3:] = [[0.0, 0.7, 0.325], [1.0, 0.5, 0.325], [1.0, 1.3, 0.325],
                     [1.0, 1.3, 0.065]]
    np.testing.assert_allclose(gate_values(spec, state), [0.5, 0.5, 0.0, 0.5])
    # With the doorway alignment term: open for long, 0.2 m before the wall's plane (half way
    # between 0.3 and 0.1), lined up with the doorway (its edges 0.15 m to each side): off;
    # 0.1 m beside it (edge 0.05 m away, at the margin): half on.
    aligned = _spec('door', DOOR_FIELDS, (0.5, 0.15, 0.05, 0.015, 0.3, 0.1, 0.05))
    state = np.zeros((2, len(DOOR_FIELDS)))
    fields = list(DOOR_FIELDS)
    for row, centre_offset in zip(state, (0.0, 0.1)):
        row[fields.index('door_open')] = 1.0
        row[fields.index('door_time_to_change')] = 1.3
        row[fields.index('door_clearance')] = 0.2
        row[fields.index('door_dx')] = 0.2
        row[fields.index('door_low_dy')] = -0.15 + centre_offset
        row[fields.index('door_high_dy')] = 0.15 + centre_offset
    np.testing.assert_allclose(gate_values(aligned, state), [0.0, 0.5])


def test_speed_limit_gate_reads_the_ratio_to_the_limit():
    spec = _spec('speed_limit', SPEED_FIELDS, (0.8, 0.95))
    state = np.zeros((4, len(SPEED_FIELDS)))
    state[:, 4] = 1.0
    state[:, 5] = [0.5, 0.8, 0.875, 1.2]
    np.testing.assert_allclose(gate_values(spec, state), [0.0, 0.0, 0.5, 1.0])


def test_ungated_specs_have_unit_gate_and_old_json_loads_without_one():
    spec = _spec('obstacle', OBSTACLE_FIELDS, ())
    assert gate_values(spec, np.zeros((3, len(OBSTACLE_FIELDS)))).tolist() == [1.0] * 3
    data = _spec('obstacle', OBSTACLE_FIELDS, (0.45, 0.1)).to_json()
    assert data['gate'] == [0.45, 0.1]
    assert ModuleSpec.from_json(data).gate == (0.45, 0.1)
    del data['gate']  # what 0.2 wrote
    assert ModuleSpec.from_json(data).gate == ()
    assert 'gate' not in spec.to_json()


def test_bad_gates_are_refused_with_the_reason():
    with pytest.raises(ValueError, match='obstacle_clearance'):
        _spec('obstacle', OBSTACLE_FIELDS[:-1], (0.45, 0.1))
    with pytest.raises(ValueError, match='off != on'):
        _spec('obstacle', OBSTACLE_FIELDS, (0.2, 0.2))
    with pytest.raises(ValueError, match='has no gate'):
        ModuleSpec(name='f', role='attribute', robot='point_mass', kind='force',
                   state_fields=('root_x', 'force'), action_dim=2, gate=(1.0, 2.0))
    assert default_gate('force', ('force',)) == ()
    assert default_gate('obstacle', OBSTACLE_FIELDS) == DEFAULT_GATES['obstacle']
    assert default_gate('obstacle', OBSTACLE_FIELDS[:-1]) == ()


def test_gated_module_leaves_the_clipped_upstream_where_inactive():
    torch_module = AttributeModule('point_mass', 'obstacle', OBSTACLE_FIELDS, 2,
                                   action_low=(-1.0, -1.0), action_high=(1.0, 1.0),
                                   gate=(0.45, 0.1))
    for p in torch_module.net.parameters():  # a module that always pushes hard
        p.data.fill_(0.3)
    twin = torch_module.to_numpy()
    state = np.zeros((3, len(OBSTACLE_FIELDS)))
    state[:, -1] = [0.8, 0.275, 0.0]  # far, half-way, touching
    upstream = np.array([[2.0, -0.5]] * 3)
    action, comp, _, _ = twin.act(state, upstream)
    clipped = np.array([1.0, -0.5])
    np.testing.assert_allclose(action[0], clipped)  # gate 0: exactly the clipped upstream
    np.testing.assert_allclose(action[1], clipped + 0.5 * comp[1])
    np.testing.assert_allclose(action[2], clipped + comp[2])
    assert np.abs(comp).min() > 0.1
    # The torch float64 path applies the same gate.
    import torch
    a64, _, _, _ = torch_module.act64(torch.from_numpy(state), torch.from_numpy(upstream),
                                      deterministic=True)
    np.testing.assert_allclose(a64.numpy(), action, atol=1e-12)
    assert isinstance(twin, NumpyModule)


def test_timeout_penalty_makes_a_timeout_a_terminal_failure():
    terms = np.array([[1.0, -0.3], [0.0, -0.3], [0.0, 0.0]])
    terminated = np.array([True, False, False])
    truncated = np.array([False, True, False])
    reward, term, trunc = training_step_reward(terms, (0, 1), terminated, truncated)
    np.testing.assert_allclose(reward, [0.7, -0.3, 0.0])
    assert term.tolist() == [True, False, False] and trunc.tolist() == [False, True, False]
    reward, term, trunc = training_step_reward(terms, (0, 1), terminated, truncated, -1.0)
    np.testing.assert_allclose(reward, [0.7, -1.3, 0.0])
    assert term.tolist() == [True, True, False] and not trunc.any()
    reward, _, _ = training_step_reward(terms, (0, 1), terminated, truncated, -1.0, -0.5)
    np.testing.assert_allclose(reward, [0.2, -1.8, 0.0])
    reward, _, _ = training_step_reward(terms, (0,), terminated, truncated, 0.0, -0.5)
    np.testing.assert_allclose(reward, [1.0, 0.0, 0.0])  # the base has no attribute term


def test_shaping_potential_falls_from_the_margin_to_contact():
    from can_policy.model.gate import shaping_potential
    spec = _spec('obstacle', OBSTACLE_FIELDS, (0.45, 0.1))
    state = np.zeros((4, len(OBSTACLE_FIELDS)))
    state[:, -1] = [0.5, 0.2, 0.1, -0.02]
    np.testing.assert_allclose(shaping_potential(spec, state), [0.0, 0.0, -0.5, -1.1])
    speed = _spec('speed_limit', SPEED_FIELDS, (0.8, 0.95))
    state = np.zeros((3, len(SPEED_FIELDS)))
    state[:, 4] = 1.0
    state[:, 5] = [0.5, 0.925, 1.0]
    np.testing.assert_allclose(shaping_potential(speed, state), [0.0, -0.5, -1.0])
    door = _spec('door', DOOR_FIELDS, (0.5, 0.15, 0.05, 0.015))
    state = np.zeros((2, len(DOOR_FIELDS)))
    state[:, -3:] = [[0.0, 0.5, 0.1], [1.0, 1.3, 0.1]]  # closed: counts; open for long: not
    np.testing.assert_allclose(shaping_potential(door, state), [-0.5, 0.0])
    assert not shaping_potential(_spec('obstacle', OBSTACLE_FIELDS, ()), state[:, :10]).any()


def test_obstacle_gate_with_a_horizon_opens_for_an_approaching_obstacle():
    spec = _spec('obstacle', OBSTACLE_FIELDS, (0.45, 0.1, 0.5))
    state = np.zeros((3, len(OBSTACLE_FIELDS)))
    fields = list(OBSTACLE_FIELDS)
    # Obstacle 1 m ahead on x (contact distance 0.15 m, clearance 0.85 m), closing at 2 m/s:
    # in 0.5 s it is 0 m away (clearance -0.15): the gate is fully on. Still: off. Receding:
    # off.
    for row, vx in zip(state, (-2.0, 0.0, 2.0)):
        row[fields.index('obstacle_dx')] = 1.0
        row[fields.index('obstacle_clearance')] = 0.85
        row[fields.index('obstacle_vx')] = vx
    np.testing.assert_allclose(gate_values(spec, state), [1.0, 0.0, 0.0])
    # The robot's own velocity counts: a robot running at a still obstacle at 1.4 m/s.
    state[1, fields.index('root_x_vel')] = 1.4
    np.testing.assert_allclose(gate_values(spec, state)[1], 0.0 if 0.85 - 0.7 > 0.45 else
                               np.clip((0.45 - 0.15) / 0.35, 0, 1))
    with pytest.raises(ValueError, match='horizon'):
        _spec('speed_limit', SPEED_FIELDS, (0.8, 0.95, 0.5))
    with pytest.raises(ValueError, match='wall_off'):
        _spec('door', DOOR_FIELDS, (0.5, 0.15, 0.05))
    # The first 0.3 door gates had two values and the wall gate (0.1, 0.03) built in.
    first = _spec('door', DOOR_FIELDS, (0.5, 0.15))
    state = np.zeros((1, len(DOOR_FIELDS)))
    state[0, -3:] = [1.0, 1.3, 0.065]
    np.testing.assert_allclose(gate_values(first, state), [0.5])


def test_progress_potential_routes_through_the_doorway_while_the_wall_is_between():
    from can_policy.model.gate import progress_potential
    reach_fields = ('root_x', 'root_y', 'root_x_vel', 'root_y_vel', 'target_x', 'target_y',
                    'target_dx', 'target_dy')
    reach = np.zeros((3, len(reach_fields)))
    reach[:, 6:8] = [1.0, 0.0]  # the target 1 m ahead on x
    door = _spec('door', DOOR_FIELDS, (0.5, 0.15, 0.05, 0.015))
    state = np.zeros((3, len(DOOR_FIELDS)))
    fields = list(DOOR_FIELDS)
    # Wall 0.5 m ahead, doorway centred 0.3 m aside at y = 0.3 (edges 0.15 and 0.45): the
    # route is |(0.5, 0.3)| twice. Wall behind the robot (crossed) or beyond the target: direct.
    state[:, fields.index('door_dx')] = [0.5, -0.2, 1.5]
    state[:, fields.index('door_low_dy')] = 0.15
    state[:, fields.index('door_high_dy')] = 0.45
    np.testing.assert_allclose(progress_potential(door, state, reach_fields, reach),
                               [-2 * np.hypot(0.5, 0.3), -1.0, -1.0])
    obstacle = _spec('obstacle', OBSTACLE_FIELDS, (0.45, 0.1))
    reach[:, 6:8] = [[0.3, 0.4], [0.0, 0.0], [-1.0, 0.0]]
    np.testing.assert_allclose(progress_potential(obstacle, np.zeros((3, 10)), reach_fields,
                                                  reach), [-0.5, 0.0, -1.0])


def test_progress_term_keeps_the_potential_at_a_timeout():
    from can_policy.rl.rollout import potential_term
    phi, phi_next = np.array([-1.0, -1.0, -1.0]), np.array([-0.9, -1.0, -0.05])
    ended = np.array([False, False, True])  # the third reached the target
    # Progress pays, standing still costs nothing but the discount, reaching ends at 0; a
    # timeout is not 'ended' (the env truncates it), so it is paid as a standing step.
    np.testing.assert_allclose(potential_term(2.0, 0.99, phi, phi_next, ended),
                               [2.0 * (0.99 * -0.9 + 1.0), 2.0 * (0.99 * -1.0 + 1.0), 2.0])


def test_door_gate_with_a_horizon_lines_up_where_the_robot_will_cross():
    fields = list(DOOR_FIELDS)
    spec = _spec('door', DOOR_FIELDS, (0.5, 0.15, 0.05, 0.015, 0.3, 0.1, 0.05, 0.5))
    now = _spec('door', DOOR_FIELDS, (0.5, 0.15, 0.05, 0.015, 0.3, 0.1, 0.05))
    state = np.zeros((3, len(DOOR_FIELDS)))
    # Open for long, 0.1 m before the wall's plane, lined up now (edges 0.15 m either side),
    # far from every box; moving toward the plane at 0.5 m/s (0.2 s to it) and sideways at
    # +1 m/s: it crosses 0.2 m up, past the upper edge. Sideways at -0.2 m/s: 0.04 m down,
    # lined up. Moving away from the plane: judged where it is.
    state[:, fields.index('door_dx')] = 0.1
    state[:, fields.index('door_low_dy')] = -0.15
    state[:, fields.index('door_high_dy')] = 0.15
    state[:, fields.index('door_open')] = 1.0
    state[:, fields.index('door_time_to_change')] = 2.0
    state[:, fields.index('door_clearance')] = 0.3
    state[:, fields.index('root_x_vel')] = [0.5, 0.5, -0.5]
    state[:, fields.index('root_y_vel')] = [1.0, -0.2, 1.0]
    np.testing.assert_allclose(gate_values(spec, state), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(gate_values(now, state), [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='horizon > 0'):
        _spec('door', DOOR_FIELDS, (0.5, 0.15, 0.05, 0.015, 0.3, 0.1, 0.05, 0.0))
    with pytest.raises(ValueError, match='root_y_vel'):
        _spec('door', DOOR_FIELDS[:3] + DOOR_FIELDS[4:],
              (0.5, 0.15, 0.05, 0.015, 0.3, 0.1, 0.05, 0.5))


def test_a_near_miss_pays_the_violation_penalty_once():
    from can_policy.model.gate import near_miss
    from can_policy.rl.rollout import near_miss_penalty
    spec = _spec('obstacle', OBSTACLE_FIELDS, (0.45, 0.1))
    state = np.zeros((4, len(OBSTACLE_FIELDS)))
    state[:, -1] = [0.2, 0.04, 0.0, -0.01]  # far, near, touching, overlapping
    np.testing.assert_array_equal(near_miss(spec, state, 0.05), [False, True, True, True])
    # Terms (reach, obstacle): the last two steps touched (-0.3): their penalty is already in
    # curriculum_reward, so only the near miss gets one here.
    terms = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, -0.3], [0.0, -0.3]])
    np.testing.assert_allclose(near_miss_penalty(spec, state, terms, (0, 1), -0.3, 0.05),
                               [0.0, -0.3, 0.0, 0.0])
    door = _spec('door', DOOR_FIELDS, (0.5, 0.15, 0.05, 0.015))
    state = np.zeros((3, len(DOOR_FIELDS)))
    # closed and 0.03 m away: near; open for long, 0.03 m: not; closed, 0.2 m: not.
    state[:, -3:] = [[0.0, 0.5, 0.03], [1.0, 1.3, 0.03], [0.0, 0.5, 0.2]]
    np.testing.assert_array_equal(near_miss(door, state, 0.05), [True, False, False])
    speed = _spec('speed_limit', SPEED_FIELDS, (0.8, 0.95))
    state = np.zeros((4, len(SPEED_FIELDS)))
    state[:, SPEED_FIELDS.index('limit')] = 2.0
    # 0.94 and 0.96 of L(t): the margin 0.05 starts at 1.9; 1.0 and above: a violation.
    state[:, SPEED_FIELDS.index('v_max')] = [1.88, 1.92, 2.0, 2.2]
    np.testing.assert_array_equal(near_miss(speed, state, 0.05), [False, True, True, True])
    terms = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, -0.06]])
    np.testing.assert_allclose(near_miss_penalty(speed, state, terms, (0, 1), -0.3, 0.05),
                               [0.0, -0.3, -0.3, 0.0])


def test_a_negative_or_unpaid_violation_margin_is_refused():
    from can_policy.rl.config import TrainConfig
    with pytest.raises(ValueError, match='violation_margin'):
        TrainConfig(task='point_mass:reach+obstacle', violation_margin=-0.1)
    with pytest.raises(ValueError, match='needs a violation_penalty'):
        TrainConfig(task='point_mass:reach+obstacle', violation_margin=0.05)
