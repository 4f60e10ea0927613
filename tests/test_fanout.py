"""
Trainer and evaluator jobs as Ray tasks (can_bringup.fanout), on a two-node Ray cluster here.

The cluster is real: ``ray start --head`` and a second ``ray start --address``, both on
127.0.0.1 (inside the test's network namespace), one CPU each, the dashboard and usage
statistics off, token authentication with a token of its own. Each node gets a repository root
of its own (CAN_FANOUT_ROOT: links to this checkout, without runs/), so the runs reach the
driver only through fanout's transfer, as from another machine.
"""

import json
import os
from pathlib import Path
import re
import secrets
import shlex
import signal
import socket
import subprocess
import sys
import tempfile
import time

from can_bringup import fanout
from modules_fixture import random_module
import pytest

TINY = ('--num-envs 8 --num-steps 64 --num-epochs 2 --no-progress --resume --no-plot '
        '--no-tensorboard')
ROOT = Path(__file__).resolve().parents[1]
TIMING_COLUMNS = ('steps_per_second', 'wall_time')
"""progress.csv columns that measure time, not training."""


def _train(run: str, task: str, seed: int, extra: str = '', steps: int = 1024) -> str:
    return (f'python -m can_policy.cli.train --task {task} --out-dir runs --run-name {run} '
            f'--seed {seed} --total-env-steps {steps} {TINY} {extra}').strip()


def _iteration(state: Path) -> int:
    """Return the iteration of a training state file, or -1 while it is missing."""
    try:
        return json.loads(state.read_text())['iteration']
    except (OSError, ValueError, KeyError):
        return -1


# -- without Ray -------------------------------------------------------------------------------
def test_commands_become_jobs_with_their_outputs_and_inputs():
    job = fanout.job_from_command(
        'python -m can_policy.cli.train --task point_mass:reach+obstacle --out-dir runs/comparison'
        ' --run-name can_seed1 --upstream reach=can_policy/models/point_mass_base '
        'obstacle_1=runs/x/module --resume')
    assert job.name == 'comparison__can_seed1' and job.outputs == ('runs/comparison/can_seed1',)
    assert job.inputs == ('runs/x/module.json', 'runs/x/module.safetensors')  # not the shipped
    job = fanout.job_from_command(
        'python -m can_policy.cli.evaluate --task point_mass:reach --modules '
        'reach=can_policy/models/point_mass_base --episodes 3 --json runs/results/eval/a.json')
    assert job.outputs == ('runs/results/eval/a.json',) and not job.inputs
    bad_commands = (
        ('echo hi', 'not a trainer'),
        ('python -m can_policy.cli.train --nope 1', 'unknown trainer arguments'),
        ('python -m can_policy.cli.train --out-dir /abs --run-name r', 'inside'),
        ('python -m can_policy.cli.evaluate --task t --modules m', '--json'))
    for bad, why in bad_commands:
        with pytest.raises(fanout.FanoutError, match=why):
            fanout.job_from_command(bad)
    with pytest.raises(fanout.FanoutError, match='two jobs write'):
        fanout.read_commands([_train('a', 'point_mass:reach', 0), '# comment', '',
                              _train('a', 'point_mass:reach', 1)])


def test_every_printed_training_command_is_a_job_writing_its_run():
    printed = subprocess.run(['bash', str(ROOT / 'tools' / 'train_modules.sh'), '--print',
                              'base', 'attributes', 'point_mass_obstacle_sparse'],
                             capture_output=True, text=True, check=True).stdout.splitlines()
    jobs = fanout.read_commands(printed)
    assert [job.outputs for job in jobs] == [
        (f'runs/{line.split("--run-name ")[1].split()[0]}',) for line in printed]
    assert all(job.argv == tuple(shlex.split(line)) for job, line in zip(jobs, printed))
    comparison = subprocess.run(['bash', str(ROOT / 'tools' / 'run_comparison.sh'), '--print',
                                 'can', '0', '1'], capture_output=True, text=True,
                                check=True).stdout.splitlines()
    assert [job.outputs for job in fanout.read_commands(comparison)] == [
        ('runs/comparison/can_seed0',), ('runs/comparison/can_seed1',)]


def test_pack_and_unpack_replace_a_directory_whole(tmp_path):
    src, dst = tmp_path / 'src', tmp_path / 'dst'
    (src / 'runs' / 'a').mkdir(parents=True)
    (src / 'runs' / 'a' / 'new.txt').write_text('new')
    (src / 'runs' / 'a' / 'state.json.tmp').write_text('half written')
    (dst / 'runs' / 'a').mkdir(parents=True)
    (dst / 'runs' / 'a' / 'old.txt').write_text('old')
    fanout.unpack(fanout.pack(src, ['runs/a', 'runs/missing']), dst, ['runs/a', 'runs/missing'])
    assert sorted(p.name for p in (dst / 'runs' / 'a').iterdir()) == ['new.txt']
    assert not (dst / 'runs' / 'missing').exists()
    assert not list(dst.rglob('.fanout_*'))


def test_bad_input_gets_one_line(tmp_path):
    (tmp_path / 'jobs.txt').write_text('rm -rf /\n')
    for args, want in ((['jobs.txt'], 'not a trainer or evaluator command'),
                       (['missing.txt'], 'No such file'), (['--root', 'nowhere'], 'no directory')):
        proc = subprocess.run([sys.executable, '-m', 'can_bringup.fanout', *args], cwd=tmp_path,
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2 and want in proc.stderr, proc.stderr
        assert 'Traceback' not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


# -- a two-node Ray cluster ------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


class Cluster:
    """``ray start --head`` and one more ``ray start --address`` on 127.0.0.1, stopped by pid."""

    def __init__(self, workdir: Path) -> None:
        self.workdir = workdir
        # Ray's socket paths must stay short: a temp dir directly under /tmp.
        self.temp_dir = tempfile.mkdtemp(prefix='canray')
        self.address = f'127.0.0.1:{_free_port()}'
        # Ray's token authentication with a token of this cluster (never ~/.ray/auth_token).
        self.env = {'RAY_AUTH_MODE': 'token', 'RAY_AUTH_TOKEN': secrets.token_hex(32),
                    'RAY_USAGE_STATS_ENABLED': '0'}
        self.nodes = []
        self.roots = []

    def _start(self, name: str, *args: str) -> subprocess.Popen:
        # The node's checkout: the repository without runs/ (which only the driver has).
        root = self.workdir / f'node_{name}'
        root.mkdir()
        fanout.mirror_root(ROOT, root, {'runs'})
        self.roots.append(root)
        log = open(self.workdir / f'ray_{name}.log', 'w')
        env = {**os.environ, **self.env, 'CAN_FANOUT_ROOT': str(root)}
        # --block: the command stays and, on SIGTERM, stops every process it started. Its own
        # session, so whatever is left can be killed by group id.
        proc = subprocess.Popen(['ray', 'start', '--block', '--node-ip-address', '127.0.0.1',
                                 '--num-cpus', '1', '--disable-usage-stats', *args],
                                stdout=log, stderr=subprocess.STDOUT, env=env,
                                start_new_session=True)
        log.close()
        proc.log_path = self.workdir / f'ray_{name}.log'
        self.nodes.append(proc)
        return proc

    def _wait_started(self, proc, timeout: float = 120.0) -> None:
        deadline = time.monotonic() + timeout
        while 'Ray runtime started' not in proc.log_path.read_text():
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f'ray start failed: {proc.log_path.read_text()[-3000:]}')
            time.sleep(0.5)

    def start(self) -> 'Cluster':
        """Start the head, then the second node; return once both run."""
        port = self.address.rsplit(':', 1)[1]
        head = self._start('head', '--head', '--port', port, '--include-dashboard=false',
                           '--temp-dir', self.temp_dir)
        self._wait_started(head)
        self._wait_started(self._start('second', '--address', self.address))
        return self

    def stop(self) -> None:
        """SIGTERM each ``ray start`` (it drains and stops its node); SIGKILL what is left."""
        for proc in reversed(self.nodes):
            if proc.poll() is None:
                proc.terminate()
        for proc in reversed(self.nodes):
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                pass
            try:
                os.killpg(proc.pid, signal.SIGKILL)  # the session's leftovers, if any
            except ProcessLookupError:
                pass
            proc.wait()
        subprocess.run(['rm', '-rf', self.temp_dir])


@pytest.fixture(scope='module')
def cluster(tmp_path_factory):
    ray_cluster = Cluster(tmp_path_factory.mktemp('cluster'))
    try:
        yield ray_cluster.start()
    finally:
        ray_cluster.stop()


def _driver(root: Path, cluster: Cluster, commands, *extra: str) -> subprocess.Popen:
    (root / 'jobs.txt').write_text('\n'.join(commands) + '\n')
    return subprocess.Popen([sys.executable, '-m', 'can_bringup.fanout', 'jobs.txt', '--address',
                             cluster.address, *extra], cwd=root, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True,
                            env={**os.environ, **cluster.env})


def _training_part(csv_text: str) -> list:
    lines = csv_text.splitlines()
    header = lines[0].split(',')
    keep = [i for i, name in enumerate(header) if name not in TIMING_COLUMNS]
    return [[row.split(',')[i] for i in keep] for row in lines]


@pytest.mark.slow
def test_jobs_land_on_both_nodes_and_match_a_local_run(cluster, tmp_path):
    driver_root, local_root = tmp_path / 'driver', tmp_path / 'local'
    for root in (driver_root, local_root):
        # An upstream checkpoint that only the driver has: it must be sent to the node.
        random_module(root / 'runs' / 'upstream', 'point_mass', 'reach', seed=4)
    commands = [_train('reach_s0', 'point_mass:reach', 0),
                _train('obstacle_s1', 'point_mass:reach+obstacle', 1,
                       '--upstream reach=runs/upstream/point_mass_reach_random'),
                # Fails when it runs (its upstream is missing), after the driver accepted it.
                _train('broken', 'point_mass:reach+obstacle', 2,
                       '--upstream reach=runs/upstream/missing')]
    driver = _driver(driver_root, cluster, commands, '--sync-interval', '2')
    # The same commands one after another, without Ray, while the cluster works.
    for command in commands[:2]:
        subprocess.run([sys.executable, *shlex.split(command)[1:]], cwd=local_root, check=True,
                       capture_output=True, timeout=300)
    out, _ = driver.communicate(timeout=400)
    assert driver.returncode == 1, out  # one job failed ...
    assert 'fanout: 2 of 3 jobs done; failed: broken' in out, out
    assert 'broken: FAILED after 2 attempt(s): JobFailed: exit 1' in out, out  # ... retried once
    records = {name: fanout._read_record(driver_root, job) for name, job in
               (('reach_s0', fanout.job_from_command(commands[0])),
                ('obstacle_s1', fanout.job_from_command(commands[1])))}
    assert {r['status'] for r in records.values()} == {'done'}
    # The jobs landed on both nodes (SPREAD, one CPU per node): each attempt logs its node.
    logs = ''.join(p.read_text() for p in (driver_root / 'runs' / 'fanout').glob('*.log'))
    assert len(set(re.findall(r'== attempt \d+ on .* \(node (\w+)\)', logs))) == 2, logs
    for run in ('reach_s0', 'obstacle_s1'):
        got, want = driver_root / 'runs' / run, local_root / 'runs' / run
        assert (got / 'module.safetensors').read_bytes() == \
            (want / 'module.safetensors').read_bytes(), run
        assert (got / 'state.safetensors').read_bytes() == \
            (want / 'state.safetensors').read_bytes(), run
        assert _training_part((got / 'progress.csv').read_text()) == \
            _training_part((want / 'progress.csv').read_text()), run
        assert 'trained 2 iterations' in (driver_root / 'runs' / 'fanout' / f'{run}.log'
                                          ).read_text()
    # The nodes' own roots were only read: the runs came back to the driver, nowhere else.
    assert not any((root / 'runs').exists() for root in cluster.roots)


@pytest.mark.slow
def test_a_killed_driver_resumes_from_the_last_synced_checkpoint(cluster, tmp_path):
    command = _train('long', 'point_mass:reach', 5, '--checkpoint-every 2', steps=40960)
    state = tmp_path / 'runs' / 'long' / 'state.json'
    driver = _driver(tmp_path, cluster, [command], '--sync-interval', '1')
    deadline = time.monotonic() + 300
    while _iteration(state) < 4:  # a checkpoint came back to the driver
        assert driver.poll() is None and time.monotonic() < deadline, driver.communicate()[0]
        time.sleep(0.2)
    os.killpg(driver.pid, signal.SIGKILL)  # the driver dies; the cluster stays
    driver.wait()
    synced = _iteration(state)
    before = (tmp_path / 'runs' / 'long' / 'progress.csv').read_text().splitlines()
    assert len(before) > 4
    driver = _driver(tmp_path, cluster, [command], '--sync-interval', '1')
    out, _ = driver.communicate(timeout=400)
    assert driver.returncode == 0, out
    after = (tmp_path / 'runs' / 'long' / 'progress.csv').read_text().splitlines()
    assert len(after) == 1 + 40960 // 512
    # Resumed, not restarted: the rows logged before the kill are kept as they were, wall
    # times included (a fresh run would log new ones).
    assert after[:1 + synced] == before[:1 + synced]
    # The same command again: done before, nothing runs.
    driver = _driver(tmp_path, cluster, [command])
    out, _ = driver.communicate(timeout=120)
    assert driver.returncode == 0 and 'long: done before' in out, out


def _evaluation(kinds, base_only, out: str) -> str:
    sys.path.insert(0, str(ROOT / 'tools'))
    import make_results
    argv = ['--task', make_results.task_of('point_mass', kinds), '--modules',
            *make_results.module_args('point_mass', kinds, base_only), '--episodes', '3',
            '--json', out]
    return 'python -m can_policy.cli.evaluate ' + shlex.join(argv)


@pytest.mark.slow
def test_evaluations_on_ray_equal_the_same_commands_run_here(cluster, tmp_path, monkeypatch):
    from can_policy.cli import evaluate
    # The results document's evaluations, as tools/make_results.py --ray makes them jobs; the
    # comparison arm's module lives in the driver's runs/ only, so it travels to the node.
    random_module(tmp_path / 'runs' / 'comparison' / 'scratch_seed0', 'point_mass', 'task',
                  seed=3, name='module')
    commands = [_evaluation(['obstacle'], False, 'runs/results/eval/obstacle__can.json'),
                _evaluation(['obstacle', 'door'], True, 'runs/results/eval/zero_shot__base.json'),
                'python -m can_policy.cli.evaluate --task point_mass:reach+obstacle --modules '
                'task=runs/comparison/scratch_seed0/module --episodes 3 --json '
                'runs/results/eval/comparison__scratch_seed0.json']
    fanout.mirror_root(ROOT, tmp_path, {'runs'})
    driver = _driver(tmp_path, cluster, commands)
    out, _ = driver.communicate(timeout=300)
    assert driver.returncode == 0, out
    nodes = set()
    monkeypatch.chdir(tmp_path)
    for command in commands:
        job = fanout.job_from_command(command)
        nodes.add(fanout._read_record(tmp_path, job)['node']['node_id'])
        argv = shlex.split(command)[3:]
        argv[-1] = str(tmp_path / 'reference.json')
        assert evaluate.main(argv) == 0  # what `python -m can_policy.cli.evaluate` runs
        assert json.loads((tmp_path / job.outputs[0]).read_text()) == json.loads(
            (tmp_path / 'reference.json').read_text()), command
    assert len(nodes) == 2, out


def test_make_results_on_ray_needs_its_output_inside_the_repository(tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / 'tools' / 'make_results.py'), '--ray',
                           '--out', str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and 'needs --out inside the repository' in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
