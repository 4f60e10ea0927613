"""
tools/trials.sh prints the trainer commands of the tuning trials, each as its name says.

The trials are the evidence behind the settings tools/train_modules.sh ships (its comments
quote them), so each must stay the shipped command with its own flags, written to
runs/trial/<name>, and mean the same gate whatever the shipped command holds.
"""

from pathlib import Path
import shlex
import subprocess

from can_policy.cli.train import build_parser

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / 'tools' / 'trials.sh'


def _printed(*names):
    done = subprocess.run(['bash', str(SCRIPT), '--print', *names], capture_output=True,
                          text=True, check=True, cwd=ROOT)
    return done.stdout.splitlines()


def _parsed(line):
    argv = shlex.split(line)
    assert argv[:3] == ['python', '-m', 'can_policy.cli.train'], line
    return build_parser().parse_args(argv[3:])


def test_every_trial_is_a_trainer_command_writing_runs_trial():
    listing = subprocess.run(['bash', str(SCRIPT), '--list'], capture_output=True, text=True,
                             check=True, cwd=ROOT).stdout
    sets = dict(line.split(': ', 1) for line in listing.splitlines())
    names = (sets['point_mass_door'].split() + sets['articulated'].split()
             + sets['articulated_speed_limit'].split() + sets['point_mass_obstacle'].split())
    assert set(sets['pmd_key'].split()) <= set(names)
    lines = _printed('point_mass_door', 'articulated', 'articulated_speed_limit',
                     'point_mass_obstacle')
    assert len(lines) == len(names)
    for name, line in zip(names, lines):
        args = _parsed(line)
        assert (args.out_dir, args.run_name, args.resume) == ('runs/trial', name, True)


def test_each_trial_names_its_gate_shaping_and_seed():
    gated, gated_seed2, plane, ungated, progress, articulated = (
        _parsed(line) for line in _printed('pmd_gated', 'pmd_gated_seed2', 'pmd_t4_plane',
                                           'pmd_nogate_seed1', 'pmd_t6_seed2', 'ad_nogate'))
    assert gated.gate and list(gated.gate_range) == [] and gated.seed == 0
    assert (gated.progress_shaping, plane.progress_shaping, ungated.progress_shaping) == (0, 0, 0)
    assert not progress.gate and progress.progress_shaping == 0.5 and progress.seed == 2
    assert gated_seed2.seed == 2
    assert plane.gate and list(plane.gate_range) == [0.5, 0.15, 0.05, 0.015, 0.5, 0.15, 0.05, 0.5]
    assert not ungated.gate and ungated.seed == 1
    assert not articulated.gate and articulated.task == 'articulated:reach+door'
    # the rest of each command is the shipped module's
    assert gated.violation_penalty == -0.3 and gated.timeout_penalty == -1.0
    assert gated.upstream == plane.upstream
    long_run = _parsed(_printed('asl_long')[0])
    # a later flag wins: the trial's budget replaces the shipped command's
    assert (long_run.total_env_steps, long_run.stop_after_terminal) == (8_000_000, 2500)
    assert list(long_run.gate_range) == [0.6, 0.9] and long_run.progress_shaping == 0
    margin = _parsed(_printed('pmo_margin5_seed2')[0])
    assert (margin.violation_margin, margin.violation_penalty, margin.seed) == (0.05, -0.3, 2)
    # The shipped door and obstacle modules train with a log-std floor; the trials from before
    # it say none, the floor trials their own.
    assert (margin.log_std_min, gated.log_std_min, plane.log_std_min) == (None, None, None)
    floors = [_parsed(line).log_std_min for line in _printed('pmd_stdmin15', 'pmd_stdmin11_seed2',
                                                             'pmo_stdmin25_seed1')]
    assert floors == [-1.5, -1.1, -2.5]
    # Behind the obstacle module: its task, its upstream, and its reward term or not.
    behind, door_only = (_parsed(line) for line in _printed('pmd_behind_obstacle',
                                                            'pmd_behind_obstacle_door_only'))
    assert behind.task == door_only.task == 'point_mass:reach+obstacle+door'
    assert list(behind.upstream) == ['reach=can_policy/models/point_mass_base',
                                     'obstacle_0=can_policy/models/point_mass_obstacle']
    assert behind.instance == 'door_0' and behind.seed == 0
    assert list(behind.extra_reward) == ['obstacle_0']
    assert list(door_only.extra_reward) == [] and door_only.log_std_min == -1.1
    tuned = _parsed(_printed('pmd_tuned_behind_obstacle')[0])
    assert tuned.init_module == 'can_policy/models/point_mass_door'
    assert (tuned.weight_initial, tuned.initial_random_level) == (1.0, 1.0)
    assert list(tuned.extra_reward) == ['obstacle_0'] and tuned.upstream == behind.upstream
    warm = _parsed(_printed('pmd_tuned_warm_to3')[0])
    assert (warm.critic_warmup_iterations, warm.timeout_penalty) == (50, -3.0)


def test_an_unknown_trial_is_one_line_and_exit_2():
    done = subprocess.run(['bash', str(SCRIPT), '--print', 'pmd_gated', 'no_such_trial'],
                          capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        'trials.sh: unknown trial or set no_such_trial (tools/trials.sh --list)']


def test_door_trials_keep_the_budget_they_were_trained_with():
    # The shipped door command trains 2500 iterations at level 1 since the twentieth session;
    # the trials from before it name the 500 they had, the budget trials their own.
    before, floor, long_run, longer = (
        _parsed(line) for line in _printed('pmd_gated', 'pmd_stdmin11_seed2', 'pmd_long_seed1',
                                           'pmd_long5k'))
    assert [(a.total_env_steps, a.stop_after_terminal) for a in (before, floor)] == [
        (5_000_000, 500)] * 2
    assert (long_run.total_env_steps, long_run.stop_after_terminal, long_run.seed) == (
        8_000_000, 2500, 1)
    assert (longer.total_env_steps, longer.stop_after_terminal) == (14_000_000, 5000)
    assert long_run.log_std_min == -1.1 and long_run.progress_shaping == 0.5
    push, hidden = (_parsed(line) for line in _printed('pmo_push_seed2', 'pmo_push_hidden'))
    assert list(push.upstream_push) == [1.0, 0.02, 20.0] and not push.upstream_push_hidden
    assert push.seed == 2 and hidden.upstream_push_hidden and hidden.log_std_min == -2.0


def test_the_refining_door_trials_and_the_level_one_arm_trials():
    # Twenty-first session: on top of the 2500-iteration door run, and the arm trained at the
    # terminal level from its first iteration.
    anneal, both, floor = (_parsed(line) for line in _printed(
        'pmd_long_anneal_seed4', 'pmd_long_anneal_to3_seed1', 'pmd_long_stdmin2'))
    assert anneal.anneal_lr and anneal.seed == 4 and anneal.timeout_penalty == -1.0
    assert both.anneal_lr and both.timeout_penalty == -3.0 and both.seed == 1
    assert not floor.anneal_lr and floor.log_std_min == -2.0
    assert {(a.total_env_steps, a.stop_after_terminal) for a in (anneal, both, floor)} == {
        (8_000_000, 2500)}
    obstacle, door = (_parsed(line) for line in _printed('ao_level1', 'ad_level1'))
    assert obstacle.curriculum == door.curriculum == 'none'
    assert obstacle.task == 'articulated:reach+obstacle' and door.task == 'articulated:reach+door'


def test_door_trials_keep_their_seed_and_learning_rate_now_the_shipped_one_anneals():
    # The shipped door command anneals the learning rate and trains seed 2 since the
    # twenty-first session: every door trial from before names the seed 0 and the constant
    # rate it was trained with.
    parsed = {args.run_name: args for args in map(_parsed, _printed('point_mass_door'))}
    assert len(parsed) > 60
    assert (parsed['pmd_long'].seed, parsed['pmd_long'].anneal_lr) == (0, False)
    assert (parsed['pmd_gated'].seed, parsed['pmd_gated'].anneal_lr) == (0, False)
    assert (parsed['pmd_long_anneal'].seed, parsed['pmd_long_anneal'].anneal_lr) == (0, True)
    assert parsed['pmd_long_anneal_seed2'].seed == 2
    annealed = {name for name, args in parsed.items() if args.anneal_lr}
    assert annealed == {name for name in parsed
                        if name.startswith(('pmd_long_anneal', 'pmd_anneal12'))}


def test_obstacle_trials_keep_their_seed_and_rate_now_the_shipped_one_anneals():
    # The shipped point-mass obstacle command anneals and trains seed 2 since the twenty-second
    # session: the obstacle trials from before name the seed 0 and the constant rate.
    parsed = {args.run_name: args for args in map(_parsed, _printed('point_mass_obstacle'))}
    assert (parsed['pmo_stdmin2'].seed, parsed['pmo_stdmin2'].anneal_lr) == (0, False)
    assert (parsed['pmo_push_hidden'].seed, parsed['pmo_push_hidden'].anneal_lr) == (0, False)
    assert (parsed['pmo_stdmin2_seed1'].seed, parsed['pmo_stdmin2_seed1'].anneal_lr) == (1, False)
    assert (parsed['pmo_anneal'].seed, parsed['pmo_anneal'].anneal_lr) == (0, True)
    annealed = {name for name, args in parsed.items() if args.anneal_lr}
    assert annealed == {'pmo_anneal', 'pmo_anneal_seed1', 'pmo_anneal_seed2', 'pmo_anneal12',
                        'pmo_anneal12_seed1', 'pmo_anneal12_seed2', 'pmo_anneal16',
                        'pmo_anneal16_seed2', 'pmo_anneal20_seed2'}
    # ... and since the twenty-third session it trains 12M env steps, 5500 iterations at the
    # terminal level: the trials from before name the 8M and 2500 they trained with.
    budgets = {name: (args.total_env_steps, args.stop_after_terminal)
               for name, args in parsed.items()}
    assert budgets['pmo_anneal12_seed1'] == (12_000_000, 5500)
    assert budgets['pmo_anneal16'] == budgets['pmo_anneal16_seed2'] == (16_000_000, 7400)
    assert parsed['pmo_anneal16'].seed == 0 and parsed['pmo_anneal16_seed2'].seed == 2
    assert budgets['pmo_anneal20_seed2'] == (20_000_000, 9400)
    assert {budgets[name] for name in budgets
            if not name.startswith(('pmo_anneal12', 'pmo_anneal16', 'pmo_anneal20'))} \
        == {(8_000_000, 2500)}
    speed = {args.run_name: args for args in map(_parsed, _printed('articulated_speed_limit'))}
    assert speed['asl_anneal24_seed1'].anneal_lr and speed['asl_anneal24_seed1'].seed == 1
    assert speed['asl_anneal24'].total_env_steps == 2_400_000
    assert not speed['asl_gate03_margin5'].anneal_lr


def test_the_comparison_trains_its_own_seeds_not_the_shipped_one():
    printed = subprocess.run(['bash', str(ROOT / 'tools' / 'run_comparison.sh'), '--print',
                              'can', '0', '1'], capture_output=True, text=True, check=True,
                             cwd=ROOT).stdout.splitlines()
    assert [_parsed(line).seed for line in printed] == [0, 1]
    assert all(_parsed(line).stop_after_terminal == 100 for line in printed)
