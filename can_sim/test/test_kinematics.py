"""The numpy kinematics agree with MuJoCo's, read through named accessors."""

from can_sim import make_env
from can_sim.robots import capsules, end_effector, robot_geometry
import mujoco
import numpy as np


def test_articulated_kinematics_match_mujoco():
    env = make_env('articulated:reach', 1)
    model = env.model
    data = mujoco.MjData(model)
    geom = robot_geometry('articulated')
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(-2.0, 2.0, 4)
        base = rng.uniform(-1.0, 1.0)
        for name, value in zip(geom.state_joints, list(q) + [base]):
            data.joint(name).qpos[0] = value
        mujoco.mj_kinematics(model, data)
        ee = end_effector(geom, q[None], np.array([base]))
        np.testing.assert_allclose(ee[0], data.site('tip').xpos[:2], atol=1e-12)
        a, b = capsules(geom, q[None], np.array([base]))
        for k, name in enumerate(geom.capsule_names):
            g = data.geom(name)
            axis = g.xmat.reshape(3, 3)[:, 2] * model.geom(name).size[1]
            ends = sorted([tuple(np.round(g.xpos[:2] - axis[:2], 12)),
                           tuple(np.round(g.xpos[:2] + axis[:2], 12))])
            mine = sorted([tuple(np.round(a[0, k], 12)), tuple(np.round(b[0, k], 12))])
            np.testing.assert_allclose(np.array(ends), np.array(mine), atol=1e-9)


def test_named_accessors_and_limits():
    pm = robot_geometry('point_mass')
    assert pm.joint_names == ('root_x', 'root_y')
    assert pm.action_low == (-1.0, -1.0) and pm.action_high == (1.0, 1.0)
    art = robot_geometry('articulated')
    assert art.joint_names == ('joint_1', 'joint_2', 'joint_3', 'joint_4')
    assert art.action_joints == ('joint_1', 'joint_2', 'joint_3', 'joint_4', 'base_slide')
    assert art.link_lengths == (0.25, 0.25, 0.25, 0.25)
    env = make_env('articulated:reach+door+obstacle', 1)
    for name in ('target', 'obstacle_0', 'door_0_lower', 'door_0_upper', 'door_0_panel'):
        assert env.model.body(name).mocapid[0] >= 0
