"""Training runs: determinism, artifacts, resume, attribute modules, and learning progress."""

import csv
import importlib.util
import json
import signal
import subprocess
import sys
import time

from can_policy.cli.evaluate import evaluate
from can_policy.cli.train import main as train_main
from can_policy.model.checkpoint import CheckpointFormatError
from can_policy.model.modules import load_cascade, load_critic, load_module, save_module
from can_policy.rl.config import TrainConfig
from can_policy.rl.trainer import build_learner, train
import numpy as np
import pytest
import torch

TINY = {'num_envs': 4, 'num_steps': 32, 'minibatch_size': 64, 'num_epochs': 2,
        'total_env_steps': 256, 'progress': False, 'plot': False, 'tensorboard': False,
        'checkpoint_every': 1}


def _tensors(module):
    return {k: v.clone() for k, v in module.state_dict().items()}


def test_same_seed_trains_to_same_weights(tmp_path, fake_env_factory):
    weights = []
    for run in ('a', 'b'):
        config = TrainConfig(out_dir=str(tmp_path), run_name=run, seed=3, **TINY)
        result = train(config, env_factory=fake_env_factory)
        weights.append(_tensors(load_module(result.module_path)))
    assert weights[0].keys() == weights[1].keys()
    for name in weights[0]:
        torch.testing.assert_close(weights[0][name], weights[1][name], rtol=0, atol=0)
    other = TrainConfig(out_dir=str(tmp_path), run_name='c', seed=4, **TINY)
    different = _tensors(load_module(train(other, env_factory=fake_env_factory).module_path))
    assert not torch.equal(different['net.0.weight'], weights[0]['net.0.weight'])


def test_run_writes_log_checkpoint_and_plot(tmp_path, fake_env_factory):
    config = TrainConfig(out_dir=str(tmp_path), run_name='r', **{**TINY, 'plot': True})
    result = train(config, env_factory=fake_env_factory)
    assert result.iterations == 2 and result.env_steps == 256
    with open(result.run_dir / 'progress.csv') as stream:
        rows = list(csv.DictReader(stream))
    assert [int(r['iteration']) for r in rows] == [0, 1]
    assert {'random_level', 'episode_reward', 'steps_per_second'} <= set(rows[0])
    assert (result.run_dir / 'training.png').stat().st_size > 0
    assert load_critic(result.module_path) is not None


def test_resume_continues_from_last_state(tmp_path, fake_env_factory):
    first = TrainConfig(out_dir=str(tmp_path), run_name='r', **TINY)
    train(first, env_factory=fake_env_factory)
    longer = TrainConfig(out_dir=str(tmp_path), run_name='r', **{**TINY, 'total_env_steps': 512})
    result = train(longer, resume=True, env_factory=fake_env_factory)
    assert [h.iteration for h in result.history] == [0, 1, 2, 3]
    assert result.env_steps == 512
    with open(result.run_dir / 'progress.csv') as stream:
        assert [int(r['iteration']) for r in csv.DictReader(stream)] == [0, 1, 2, 3]


def test_attribute_module_on_frozen_base(tmp_path, fake_env_factory):
    base_cfg = TrainConfig(out_dir=str(tmp_path), run_name='base', **TINY)
    base = train(base_cfg, env_factory=fake_env_factory)
    before = _tensors(load_module(base.module_path))
    cfg = TrainConfig(task='point_mass:reach+obstacle', upstream=(str(base.module_path),),
                      out_dir=str(tmp_path), run_name='obst', weight_ramp_iterations=4,
                      **TINY)
    result = train(cfg, env_factory=fake_env_factory)
    module = load_module(result.module_path)
    assert module.spec.kind == 'obstacle' and module.spec.is_attribute
    assert [h.weight for h in result.history] == [pytest.approx(0.1), pytest.approx(0.325)]
    assert float(module.weight) == pytest.approx(0.325)
    after = _tensors(load_module(base.module_path))
    for name in before:
        torch.testing.assert_close(before[name], after[name], rtol=0, atol=0)


def test_attribute_training_needs_every_instance_served(tmp_path, fake_env_factory):
    cfg = TrainConfig(task='point_mass:reach+obstacle', out_dir=str(tmp_path), **TINY)
    with pytest.raises(ValueError, match='served by no module'):
        train(cfg, env_factory=fake_env_factory)


def _loud_base(tmp_path, fake_env_factory, weight_scale):
    """Train a tiny base, scale its output layer's weights and set its bias to 5; its path."""
    base = train(TrainConfig(out_dir=str(tmp_path), run_name='base', **TINY),
                 env_factory=fake_env_factory)
    loud = load_module(base.module_path)
    with torch.no_grad():
        loud.net[-1].weight.mul_(weight_scale)
        loud.net[-1].bias.fill_(5.0)
    return save_module(loud, tmp_path / 'loud')


def test_attribute_module_reads_the_clipped_upstream_action(tmp_path, fake_env_factory):
    # A base that asks for far more than the actuators (limits +-1) give.
    loud_path = _loud_base(tmp_path, fake_env_factory, weight_scale=2000.0)
    means = {}
    for clip in (True, False):
        cfg = TrainConfig(task='point_mass:reach+obstacle', upstream=(str(loud_path),),
                          out_dir=str(tmp_path), run_name=f'clip{clip}', clip_upstream=clip,
                          **TINY)
        module = load_module(train(cfg, env_factory=fake_env_factory).module_path)
        assert module.spec.clips_upstream == clip
        # The normalizer saw the actor inputs of the rollouts: the a_(i-1) columns.
        means[clip] = module.normalizer.mean.numpy()[-2:]
    assert np.all(np.abs(means[True]) <= 1.0 + 1e-9), means
    assert np.abs(means[False]).max() > 2.0, means


def test_log_std_per_limit_scales_the_initial_noise(tmp_path, fake_env_factory):
    def narrow(task='point_mass:reach', num_envs=1):
        env = fake_env_factory(task, num_envs)
        env.action_low, env.action_high = np.array([-1.0, -0.25]), np.array([1.0, 0.25])
        return env
    stds = {}
    for per_limit in (True, False):
        cfg = TrainConfig(out_dir=str(tmp_path), run_name=f'p{per_limit}', log_std_init=-0.5,
                          log_std_per_limit=per_limit, learning_rate=1e-12,
                          **{**TINY, 'total_env_steps': 128})
        stds[per_limit] = load_module(train(cfg, env_factory=narrow).module_path).std()
    np.testing.assert_allclose(stds[True].detach().numpy(), np.exp(-0.5) * np.array([1, 0.25]),
                               rtol=1e-4)
    np.testing.assert_allclose(stds[False].detach().numpy(), np.exp(-0.5) * np.ones(2),
                               rtol=1e-4)


def test_scratch_policy_reads_the_whole_task_and_earns_every_term(tmp_path, fake_env_factory):
    cfg = TrainConfig(task='point_mass:reach+obstacle', scratch=True, out_dir=str(tmp_path),
                      run_name='scratch', curriculum='none', **TINY)
    result = train(cfg, env_factory=fake_env_factory)
    module = load_module(result.module_path)
    assert module.spec.role == 'monolithic' and module.spec.kind == 'task'
    assert module.spec.source_instances == ('reach', 'obstacle_0')
    env = fake_env_factory('point_mass:reach+obstacle', 1)
    assert module.spec.state_fields == tuple(
        f'{inst}/{f}' for inst in env.instances for f in env.state_fields(inst))
    # Trained on the sum of all terms: the training reward is the env's total reward.
    rows = [h for h in result.history if h.episodes]
    assert rows and all(h.episode_reward == pytest.approx(h.episode_return) for h in rows)
    # Evaluated alone, whatever instance it is paired with.
    cascade = load_cascade([('reach', str(result.module_path))], env)
    assert cascade.instances == ('task',)
    stats = evaluate(cascade, fake_env_factory, 'point_mass:reach+obstacle', episodes=4)
    assert stats.episodes == 4 and 0.0 <= stats.success_rate <= 1.0
    with pytest.raises(ValueError, match='from scratch'):
        TrainConfig(task='point_mass:reach+obstacle', scratch=True,
                    upstream=(str(result.module_path),))


def _behind_a_trained_obstacle_module(tmp_path, fake_env_factory):
    """Train a base and an obstacle module; return the two-obstacle task set up behind them."""
    base = train(TrainConfig(out_dir=str(tmp_path), run_name='base', **TINY),
                 env_factory=fake_env_factory).module_path
    obstacle = train(TrainConfig(task='point_mass:reach+obstacle', upstream=(str(base),),
                                 out_dir=str(tmp_path), run_name='o0', **TINY),
                     env_factory=fake_env_factory).module_path
    task = 'point_mass:reach+obstacle+obstacle'
    upstream = (f'reach={base}', f'obstacle_0={obstacle}')
    return task, upstream, fake_env_factory(task, 1), obstacle


def test_extra_reward_adds_the_upstream_instances_terms(tmp_path, fake_env_factory):
    task, upstream, env, _ = _behind_a_trained_obstacle_module(tmp_path, fake_env_factory)
    assert build_learner(TrainConfig(task=task, upstream=upstream), env).reward_terms == (0, 2)
    assert build_learner(TrainConfig(task=task, upstream=upstream,
                                     extra_reward=('obstacle_0',)), env).reward_terms == (0, 2, 1)
    # Trained on every term of the task: the training reward is the env's total reward.
    result = train(TrainConfig(task=task, upstream=upstream, extra_reward=('obstacle_0',),
                               out_dir=str(tmp_path), run_name='o1', **TINY),
                   env_factory=fake_env_factory)
    rows = [h for h in result.history if h.episodes]
    assert rows and all(h.episode_reward == pytest.approx(h.episode_return) for h in rows)
    for extra, match in ((('reach',), 'not attribute instances served'),
                         (('obstacle_1',), 'not attribute instances served')):
        with pytest.raises(ValueError, match=match):
            build_learner(TrainConfig(task=task, upstream=upstream, extra_reward=extra), env)
    with pytest.raises(ValueError, match='twice'):
        TrainConfig(task=task, extra_reward=('obstacle_0', 'obstacle_0'))
    with pytest.raises(ValueError, match='from scratch'):
        TrainConfig(task=task, scratch=True, extra_reward=('obstacle_0',))


def test_init_module_starts_from_the_checkpoint_behind_new_upstream(tmp_path, fake_env_factory):
    task, upstream, env, first = _behind_a_trained_obstacle_module(tmp_path, fake_env_factory)
    start = _tensors(load_module(first))
    learner = build_learner(TrainConfig(task=task, upstream=upstream, init_module=str(first)),
                            env)
    got = _tensors(learner.module)
    assert got.keys() == start.keys()
    for name in start:
        torch.testing.assert_close(got[name], start[name], rtol=0, atol=0)
    fresh = _tensors(build_learner(TrainConfig(task=task, upstream=upstream), env).module)
    assert any(not torch.equal(fresh[n], start[n]) for n in start if n in fresh)
    # Trained on from there (the first iteration's update moves it).
    tuned = train(TrainConfig(task=task, upstream=upstream, init_module=str(first),
                              weight_initial=1.0, out_dir=str(tmp_path), run_name='o1',
                              **TINY), env_factory=fake_env_factory)
    assert float(load_module(tuned.module_path).weight) == pytest.approx(1.0)
    # With a critic warm-up as long as the run, the module (weights, normalizer) stays put.
    warm = train(TrainConfig(task=task, upstream=upstream, init_module=str(first),
                             critic_warmup_iterations=2, out_dir=str(tmp_path), run_name='w',
                             **TINY), env_factory=fake_env_factory)
    assert [h.iteration for h in warm.history] == [0, 1]
    kept = _tensors(load_module(warm.module_path))
    for name in start:
        if name != 'weight':  # w_i follows its schedule
            torch.testing.assert_close(kept[name], start[name], rtol=0, atol=0)
    moved = _tensors(load_module(tuned.module_path))
    assert any(not torch.equal(moved[n], start[n]) for n in start if n != 'weight')
    with pytest.raises(ValueError, match='not a obstacle attribute module|base trains fresh'):
        build_learner(TrainConfig(task='point_mass:reach', init_module=str(first)),
                      fake_env_factory('point_mass:reach', 1))
    with pytest.raises(ValueError, match='from scratch'):
        TrainConfig(task=task, scratch=True, init_module=str(first))


def test_console_rejects_bad_config(capsys):
    assert train_main(['--num-envs', '0']) == 2
    assert 'num_envs must be positive' in capsys.readouterr().err


@pytest.mark.slow
def test_short_run_improves_reach_at_low_level(tmp_path):
    can_sim = pytest.importorskip('can_sim')
    from can_policy.cli.evaluate import evaluate
    from can_policy.model.modules import Cascade
    level = 0.05
    config = TrainConfig(task='point_mass:reach', total_env_steps=40_960, num_envs=32,
                         num_steps=64, learning_rate=3e-4, curriculum='none',
                         terminal_random_level=level, out_dir=str(tmp_path), run_name='pm',
                         progress=False, plot=False, tensorboard=False, seed=0)
    torch.manual_seed(0)
    result = train(config)
    trained = load_module(result.module_path)
    untrained = train(TrainConfig(**{**config.__dict__, 'total_env_steps': 1,
                                     'num_envs': 1, 'num_steps': 256, 'run_name': 'u'}))
    scores = []
    for path in (untrained.module_path, result.module_path):
        cascade = Cascade([(load_module(path), 'reach')])
        scores.append(evaluate(cascade, can_sim.make_env, 'point_mass:reach', episodes=64,
                               random_level=level, seed=1).success_rate)
    assert trained.spec.robot == 'point_mass'
    assert scores[1] >= scores[0] + 0.3, scores


def test_a_torn_training_state_is_refused_on_resume(tmp_path, fake_env_factory):
    config = TrainConfig(out_dir=str(tmp_path), run_name='r', **TINY)
    result = train(config, env_factory=fake_env_factory)
    old_json = (result.run_dir / 'state.json').read_text()
    longer = TrainConfig(out_dir=str(tmp_path), run_name='r', **{**TINY, 'total_env_steps': 512})
    train(longer, resume=True, env_factory=fake_env_factory)
    (result.run_dir / 'state.json').write_text(old_json)  # iteration 2's JSON, 4's weights
    with pytest.raises(CheckpointFormatError, match='of iteration 2.*torn pair'):
        train(longer, resume=True, env_factory=fake_env_factory)


def test_ctrl_c_ends_training_at_an_iteration_with_module_plot_and_state(tmp_path):
    run = tmp_path / 'run'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'can_policy.cli.train', '--task', 'point_mass:reach',
         '--num-envs', '4', '--num-steps', '64', '--minibatch-size', '64', '--num-epochs', '2',
         '--total-env-steps', '10000000', '--no-progress', '--no-tensorboard',
         '--checkpoint-every', '1000', '--out-dir', str(tmp_path), '--run-name', 'run'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while _rows(run) < 2:
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert 'Traceback' not in err and 'can_train: interrupted:' in err, err
    rows = _rows(run)
    meta = json.loads((run / 'module.json').read_text())
    assert meta['training']['interrupted'] and meta['training']['iterations'] == rows
    assert json.loads((run / 'state.json').read_text())['iteration'] == rows
    assert (run / 'training.png').stat().st_size > 0
    load_module(str(run / 'module'))


def _rows(run):
    try:
        with open(run / 'progress.csv') as stream:
            return sum(1 for _ in csv.DictReader(stream))
    except FileNotFoundError:
        return 0


def test_tensorboard_is_off_by_default_and_refused_without_the_package(monkeypatch, capsys):
    assert TrainConfig().tensorboard is False
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, 'find_spec',
                        lambda name, *a: None if name == 'tensorboard' else real(name, *a))
    with pytest.raises(ValueError, match='tensorboard package is not installed'):
        TrainConfig(tensorboard=True)
    assert train_main(['--task', 'point_mass:reach', '--tensorboard']) == 2
    assert 'tensorboard package is not installed' in capsys.readouterr().err


def test_upstream_pushes_are_bounded_timed_and_seeded():
    from can_policy.rl.rollout import EpisodeState, step_pushes
    low, high = np.array([-1.0, -0.5]), np.array([1.0, 0.5])

    def run(seed, steps=400):
        episodes = EpisodeState({}, np.zeros(64), np.zeros(64), np.zeros(64))
        rng = np.random.default_rng(seed)
        return np.stack([step_pushes(episodes, (0.8, 0.05, 6), low, high, rng)
                         for _ in range(steps)])
    pushes = run(5)
    assert np.array_equal(pushes, run(5)) and not np.array_equal(pushes, run(6))
    assert np.all(np.abs(pushes) <= 0.8 * (high - low) / 2 + 1e-12)
    on = np.abs(pushes).sum(-1) > 0
    # A push holds one value for 1 to 6 steps; with none running one starts at rate 0.05.
    runs = []
    for env in range(on.shape[1]):
        length = 0
        for t in range(on.shape[0]):
            if on[t, env] and length and np.array_equal(pushes[t, env], pushes[t - 1, env]):
                length += 1
                continue
            if length:
                runs.append(length)
            length = int(on[t, env])
    assert runs and max(runs) <= 6 and min(runs) >= 1
    # Expected share of pushed steps: mean length 3.5 against 1 / 0.05 = 20 idle steps.
    assert 0.08 < on.mean() < 0.22, on.mean()


class _RecordingEnv:
    """A FakeEnv that keeps every action it is given."""

    def __init__(self, env, actions):
        self._env, self._actions = env, actions

    def step(self, action):
        self._actions.append(np.array(action))
        return self._env.step(action)

    def __getattr__(self, name):
        return getattr(self._env, name)


def test_upstream_push_changes_what_the_module_reads_or_only_what_is_applied(
        tmp_path, fake_env_factory):
    # A base saturated at the limits whatever it sees: clip(a_0) is +1.
    loud_path = _loud_base(tmp_path, fake_env_factory, weight_scale=0.0)
    actions = {}
    for name, push, hidden in (('none', (), False), ('read', (1.0, 1.0, 3), False),
                               ('hidden', (1.0, 1.0, 3), True)):
        seen = actions.setdefault(name, [])
        cfg = TrainConfig(task='point_mass:reach+obstacle', upstream=(str(loud_path),),
                          out_dir=str(tmp_path), run_name=name, upstream_push=push,
                          upstream_push_hidden=hidden, **TINY)
        train(cfg, env_factory=lambda task, num_envs, seen=seen: _RecordingEnv(
            fake_env_factory(task, num_envs), seen))
        actions[name] = np.abs(np.concatenate(seen))
    # The compensation alone (w = 0.1 at first) moves a saturated +1 by little; a pushed
    # a_(i-1) is clipped to the limits before it is read, so it goes inside them, and a
    # hidden push is added after the compensation, so it goes beyond them.
    small = actions['none'].max() - 1.0
    assert (actions['none'] < 0.5).mean() == 0.0
    assert (actions['read'] < 0.5).mean() > 0.05 and actions['read'].max() - 1.0 < small + 0.1
    assert actions['hidden'].max() - 1.0 > small + 0.3


def test_upstream_push_is_checked():
    for bad in ((1.0, 0.1), (0.0, 0.1, 5), (1.0, 1.5, 5), (1.0, 0.1, 2.5),
                (float('nan'), 0.1, 5), (float('inf'), 0.1, 5)):
        with pytest.raises(ValueError, match='upstream_push'):
            TrainConfig(upstream_push=bad)
    with pytest.raises(ValueError, match='from scratch'):
        TrainConfig(upstream_push=(1.0, 0.1, 5), scratch=True, task='point_mass:reach')
    assert train_main(['--upstream-push', '1', '0.1']) == 2
