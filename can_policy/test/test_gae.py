"""GAE against closed-form answers, with and without time-limit bootstrapping."""

from can_policy.rl.ppo import compute_gae
import numpy as np
import pytest

SETTINGS = [(0.99, 0.95), (0.9, 0.8), (0.5, 1.0), (0.97, 0.0), (1.0, 1.0)]


def _closed_form_no_done(rewards, values, bootstrap, gamma, lam):
    """A_t = sum_k (gamma lam)^k delta_{t+k} for one env without episode ends."""
    steps = len(rewards)
    next_values = np.append(values[1:], bootstrap)
    deltas = rewards + gamma * next_values - values
    return np.array([
        sum((gamma * lam) ** k * deltas[t + k] for k in range(steps - t)) for t in range(steps)
    ])


@pytest.mark.parametrize('gamma,lam', SETTINGS)
def test_gae_without_episode_end_matches_sum_of_deltas(gamma, lam):
    rng = np.random.default_rng(0)
    steps, envs = 7, 3
    rewards = rng.normal(size=(steps, envs))
    values = rng.normal(size=(steps, envs))
    bootstrap = rng.normal(size=envs)
    next_values = np.vstack([values[1:], bootstrap])
    no = np.zeros((steps, envs), bool)
    result = compute_gae(rewards, values, next_values, no, no, gamma, lam)
    for e in range(envs):
        expected = _closed_form_no_done(rewards[:, e], values[:, e], bootstrap[e], gamma, lam)
        np.testing.assert_allclose(result.advantages[:, e], expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(result.returns, result.advantages + values, rtol=1e-12)


@pytest.mark.parametrize('gamma', [0.99, 0.9, 0.5])
def test_lambda_one_gives_discounted_return_plus_bootstrap(gamma):
    rewards = np.array([[1.0], [2.0], [3.0], [4.0]])
    values = np.array([[0.5], [-1.0], [2.0], [0.25]])
    bootstrap = 10.0
    next_values = np.vstack([values[1:], [[bootstrap]]])
    no = np.zeros((4, 1), bool)
    result = compute_gae(rewards, values, next_values, no, no, gamma, 1.0)
    for t in range(4):
        mc = sum(gamma ** k * rewards[t + k, 0] for k in range(4 - t)) + gamma ** (4 - t) * 10.0
        assert result.returns[t, 0] == pytest.approx(mc, abs=1e-12)


@pytest.mark.parametrize('gamma,lam', SETTINGS)
def test_termination_cuts_bootstrap_and_trace(gamma, lam):
    # Episode 1 terminates at t=1 (V(final) must be ignored); episode 2 runs t=2..3 and the
    # rollout ends with a bootstrap.
    r = np.array([1.0, 2.0, 3.0, 4.0])
    v = np.array([0.1, 0.2, 0.3, 0.4])
    v_final = 99.0  # value of the terminal observation: must not be used
    boot = 0.7
    next_v = np.array([0.2, v_final, 0.4, boot])
    term = np.array([False, True, False, False])
    trunc = np.zeros(4, bool)
    res = compute_gae(r[:, None], v[:, None], next_v[:, None], term[:, None], trunc[:, None],
                      gamma, lam)
    d1 = r[1] - v[1]
    d0 = r[0] + gamma * v[1] - v[0]
    d3 = r[3] + gamma * boot - v[3]
    d2 = r[2] + gamma * v[3] - v[2]
    expected = [d0 + gamma * lam * d1, d1, d2 + gamma * lam * d3, d3]
    np.testing.assert_allclose(res.advantages[:, 0], expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize('gamma,lam', SETTINGS)
def test_truncation_bootstraps_from_final_observation(gamma, lam):
    # Episode 1 is cut by the time limit at t=1: its last delta bootstraps from V(final obs),
    # but the trace does not run into the next episode.
    r = np.array([1.0, 2.0, 3.0])
    v = np.array([0.5, 0.4, 0.3])
    v_final = 9.0
    boot = 0.2
    next_v = np.array([0.4, v_final, boot])
    term = np.zeros(3, bool)
    trunc = np.array([False, True, False])
    res = compute_gae(r[:, None], v[:, None], next_v[:, None], term[:, None], trunc[:, None],
                      gamma, lam)
    d1 = r[1] + gamma * v_final - v[1]
    d0 = r[0] + gamma * v[1] - v[0]
    d2 = r[2] + gamma * boot - v[2]
    np.testing.assert_allclose(res.advantages[:, 0], [d0 + gamma * lam * d1, d1, d2],
                               rtol=1e-12, atol=1e-12)
    # The same step marked terminated instead loses exactly gamma * V(final obs).
    res_t = compute_gae(r[:, None], v[:, None], next_v[:, None], trunc[:, None], term[:, None],
                        gamma, lam)
    assert res.advantages[1, 0] - res_t.advantages[1, 0] == pytest.approx(gamma * v_final)
