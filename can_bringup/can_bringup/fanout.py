r"""
fanout: run independent trainer and evaluator commands as Ray tasks, here or on a cluster.

    tools/train_modules.sh --print attributes | python -m can_bringup.fanout
    tools/train_modules.sh --print attributes | python -m can_bringup.fanout --address HEAD:6379

Each line of the input is one job: the exact command the single-machine path runs
(``python -m can_policy.cli.train ...`` as ``tools/train_modules.sh --print`` and
``tools/run_comparison.sh --print`` print it, or ``python -m can_policy.cli.evaluate ...``).
Blank lines and ``#`` comments are skipped. What a job writes is read from its command: the
trainer's run directory (``--out-dir``/``--run-name``), the evaluator's ``--json`` file.

* **Where.** Without ``--address`` a Ray instance starts on this machine (on 127.0.0.1, one job
  per core: ``--num-cpus``); with it the driver joins that cluster (``ray start --head`` on one
  machine, ``ray start --address HEAD:6379`` on the others). Jobs are spread over the nodes
  (one CPU each; the trainer runs on one thread).
* **Files.** Every node needs the repository and its environment (``source env.sh`` before
  ``ray start``), at the driver's path or at ``CAN_FANOUT_ROOT`` on that node. A job runs in a
  scratch directory of its node that links to the node's repository, except ``runs/``: the
  files it needs from the driver's ``runs/`` (a run to resume, checkpoints it reads) are sent
  from the driver, and what it writes there comes back, while it runs (every
  ``--sync-interval`` s, so a lost node or driver loses little) and when it ends. Its output
  goes to ``runs/fanout/<job>.log``; ``runs/fanout/<job>.json`` records the command, the node,
  the attempts and the outcome.
* **Evaluations** run inside the Ray worker (``can_policy.cli.evaluate.main`` with the
  command's arguments, what ``python -m`` would run): no new interpreter, torch and MuJoCo
  import for each of many short jobs. Trainer commands run as child processes.
* **Failures.** A job that exits non-zero, or whose worker or node dies, is retried
  (``--retries``, default 1; a trainer command resumes from what came back); one that still
  fails is reported with the end of its log, and the others go on. The exit status is 1 when
  a job failed.
* **Resume.** Run the same command again after the driver died: jobs whose record says
  done with the same command are skipped, the others start again from what came back (the
  trainer's ``--resume``).

Ray's dashboard UI and its usage statistics are off. Ray authenticates every connection with a
token: a local instance gets one of its own; to join a cluster, set ``RAY_AUTH_TOKEN`` (or
``RAY_AUTH_TOKEN_PATH``) to the token its nodes were started with.
"""

import argparse
import dataclasses
import datetime
import hashlib
import io
import json
import os
from pathlib import Path, PurePosixPath
import secrets
import shlex
import shutil
import socket
import subprocess
import sys
import tarfile
import tempfile
import threading
import time
import traceback
from typing import Any, Callable, Iterable, Optional, Sequence

from can_bringup.supervise import parent_death_signal
from can_policy.model.checkpoint import CHECKSUM_KEY

JOURNAL = PurePosixPath('runs/fanout')
"""Where each job's record (``<job>.json``) and log (``<job>.log``) go, in the driver's root."""
TRAIN = ('python', '-m', 'can_policy.cli.train')
"""The trainer's command (``tools/train_modules.sh --print``)."""
EVALUATE = ('python', '-m', 'can_policy.cli.evaluate')
"""The evaluator's command (``tools/make_results.py`` prints it)."""
CHECKPOINT_SUFFIXES = ('.json', '.safetensors')
"""The files of a checkpoint stem."""
SCRATCH_PREFIX = 'can_fanout_'
"""Scratch directories of running jobs: ``<tmp>/can_fanout_<worker pid>_<random>``."""


class FanoutError(Exception):
    """A job cannot be run as given; the text says why."""


class JobFailed(Exception):
    """A job's command exited non-zero (raised in the task, so that Ray retries it)."""


@dataclasses.dataclass(frozen=True)
class Job:
    """One command, with the paths (relative to the root) it reads from and writes to runs/."""

    name: str
    """Short name, unique in a batch: the journal's file name."""
    argv: tuple
    """The command, as the single-machine path runs it."""
    outputs: tuple
    """Paths it writes (directories or files), sent back to the driver."""
    inputs: tuple = ()
    """Paths under the outputs' top folders it reads, sent from the driver."""

    @property
    def command(self) -> str:
        """Return the command as one shell line."""
        return shlex.join(self.argv)

    @property
    def log(self) -> str:
        """Return the job's log file (relative)."""
        return str(JOURNAL / f'{self.name}.log')

    @property
    def record(self) -> str:
        """Return the job's record file (relative)."""
        return str(JOURNAL / f'{self.name}.json')

    @property
    def private(self) -> set:
        """Return the top folders the job gets from the driver rather than from its node."""
        return {PurePosixPath(p).parts[0] for p in (*self.outputs, *self.inputs, self.log)}


def _relative(path: str, what: str) -> str:
    pure = PurePosixPath(path)
    if pure.is_absolute() or '..' in pure.parts:
        raise FanoutError(f'{what} {path} must be a path inside the repository')
    return str(pure)


def _checkpoint_files(stem: str) -> list[str]:
    if stem.endswith(CHECKPOINT_SUFFIXES):
        stem = stem.rsplit('.', 1)[0]
    return [stem + suffix for suffix in CHECKPOINT_SUFFIXES]


def _name_of(path: str) -> str:
    parts = PurePosixPath(path).parts
    return '__'.join(parts[1:] if parts[0] == 'runs' and len(parts) > 1 else parts)


def job_from_command(line: str) -> Job:
    """Return the Job of one trainer or evaluator command line; raise FanoutError."""
    argv = shlex.split(line)
    if tuple(argv[:3]) == TRAIN:
        from can_policy.cli.train import build_parser, config_from_args
        from can_policy.rl.trainer import run_dir_for
        args, unknown = build_parser().parse_known_args(argv[3:])
        if unknown:
            raise FanoutError(f'unknown trainer arguments {unknown} in: {line}')
        try:
            config = config_from_args(args)
        except ValueError as exc:
            raise FanoutError(f'invalid trainer configuration ({exc}) in: {line}') from None
        run_dir = _relative(str(run_dir_for(config)), 'the run directory')
        top = PurePosixPath(run_dir).parts[0]
        inputs = []
        for entry in config.upstream:
            stem = entry.split('=', 1)[-1]
            if PurePosixPath(stem).parts[0] == top:  # a checkpoint among the runs
                inputs += _checkpoint_files(_relative(stem, 'the upstream checkpoint'))
        return Job(_name_of(run_dir), tuple(argv), (run_dir,), tuple(inputs))
    if tuple(argv[:3]) == EVALUATE:
        from can_policy.cli.evaluate import build_parser
        args, unknown = build_parser().parse_known_args(argv[3:])
        if unknown or not args.json:
            raise FanoutError(f'an evaluation job needs --json OUT (and no unknown arguments): '
                              f'{line}')
        out = _relative(args.json, 'the evaluation output')
        top = PurePosixPath(out).parts[0]
        inputs = []
        for entry in args.modules:
            stem = entry.split('=', 1)[-1]
            if PurePosixPath(stem).parts[0] == top:
                inputs += _checkpoint_files(_relative(stem, 'the checkpoint'))
        return Job(_name_of(out), tuple(argv), (out,), tuple(inputs))
    raise FanoutError(f'not a trainer or evaluator command ({" ".join(TRAIN)} ... or '
                      f'{" ".join(EVALUATE)} ...): {line}')


def read_commands(stream: Iterable[str]) -> list[Job]:
    """Return the jobs of command lines (blank lines and ``#`` comments skipped)."""
    jobs = [job_from_command(line) for line in stream
            if line.strip() and not line.lstrip().startswith('#')]
    names = [job.name for job in jobs]
    for name in set(names):
        if names.count(name) > 1:
            raise FanoutError(f'two jobs write {name}: a job must have outputs of its own')
    return jobs


# -- moving files between the driver and the nodes -------------------------------------------
PACK_ATTEMPTS = 20
"""Tars taken before :func:`pack` gives up waiting for a checkpoint pair to be whole."""


def pack(root: Path, paths: Iterable[str]) -> bytes:
    """
    Return a tar of the existing ``paths`` under ``root`` (missing ones are left out).

    A checkpoint is written as two renames (weights, then JSON): a tar taken between them
    would hold a torn pair, which ``--resume`` refuses, so the tar is taken again (a few ms
    later) until every JSON's recorded weights checksum matches the weights beside it.
    """
    paths = list(paths)
    data = b''
    for _ in range(PACK_ATTEMPTS):
        buffer = io.BytesIO()
        with tarfile.open(fileobj=buffer, mode='w') as tar:
            for path in paths:
                if (root / path).exists():
                    # Not a checkpoint's temporary file (it is renamed over the real one).
                    tar.add(root / path, arcname=path,
                            filter=lambda info: None if info.name.endswith('.tmp') else info)
        data = buffer.getvalue()
        if _pairs_whole(data):
            break
        time.sleep(0.05)
    return data


def _pairs_whole(data: bytes) -> bool:
    """Return whether every NAME.json with a weights checksum matches its NAME.safetensors."""
    with tarfile.open(fileobj=io.BytesIO(data), mode='r') as tar:
        members = {m.name: m for m in tar.getmembers() if m.isfile()}
        for name, member in members.items():
            if not name.endswith('.json'):
                continue
            weights = members.get(name[:-len('.json')] + '.safetensors')
            if weights is None:
                continue
            try:
                recorded = json.loads(tar.extractfile(member).read()).get(CHECKSUM_KEY)
            except (ValueError, AttributeError):
                continue
            if recorded and hashlib.sha256(
                    tar.extractfile(weights).read()).hexdigest() != recorded:
                return False
    return True


def unpack(data: bytes, root: Path, paths: Iterable[str]) -> None:
    """
    Replace each of ``paths`` under ``root`` with its copy in the tar ``data``.

    Each path is written beside its place and then renamed over it, so a reader never sees a
    half-written directory; a path that is not in the tar is left as it is.
    """
    paths = list(paths)
    if not paths:
        return
    # Beside the places (one file system, for the renames), not in the root itself.
    beside = root / PurePosixPath(paths[0]).parts[0]
    beside.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=beside, prefix='.fanout_') as tmp:
        with tarfile.open(fileobj=io.BytesIO(data), mode='r') as tar:
            tar.extractall(tmp, filter='data')
        for path in paths:
            new = Path(tmp) / path
            if not new.exists():
                continue
            place = root / path
            place.parent.mkdir(parents=True, exist_ok=True)
            if place.is_dir() and not place.is_symlink():
                old = Path(tmp) / '.old'
                place.rename(old)
                new.rename(place)
                shutil.rmtree(old)
            else:
                os.replace(new, place)


class Collector:
    """
    The driver's end of the file transfer, as a Ray actor on the driver's node.

    ``fetch`` packs what a job needs from the driver's root; ``store`` writes what the job sent
    back; ``started`` counts the attempts of each job.
    """

    def __init__(self, root: str) -> None:
        self.root = Path(root)
        self.attempts: dict[str, int] = {}

    def fetch(self, paths: list[str]) -> bytes:
        """Return the tar of ``paths`` as the driver has them."""
        return pack(self.root, paths)

    def store(self, data: bytes, paths: list[str]) -> None:
        """Write ``paths`` from the tar ``data`` into the driver's root."""
        unpack(data, self.root, paths)

    def started(self, name: str) -> int:
        """Count one more attempt of ``name``; return its number."""
        self.attempts[name] = self.attempts.get(name, 0) + 1
        return self.attempts[name]

    def count(self, name: str) -> int:
        """Return how many attempts of ``name`` started."""
        return self.attempts.get(name, 0)


def mirror_root(node_root: Path, scratch: Path, private: set) -> None:
    """Link every top-level entry of the node's repository into ``scratch``, but ``private``."""
    for entry in node_root.iterdir():
        if entry.name not in private:
            (scratch / entry.name).symlink_to(entry)


def _remove_stale_scratch() -> None:
    """Remove scratch directories of workers that died (killed with their driver)."""
    for path in Path(tempfile.gettempdir()).glob(f'{SCRATCH_PREFIX}*_*'):
        pid = path.name[len(SCRATCH_PREFIX):].split('_', 1)[0]
        if pid.isdigit() and not Path(f'/proc/{pid}').exists():
            shutil.rmtree(path, ignore_errors=True)


def _modified(root: Path, paths: Iterable[str]) -> float:
    latest = 0.0
    for path in paths:
        full = root / path
        for item in [full, *full.rglob('*')] if full.is_dir() else [full]:
            if item.exists():
                latest = max(latest, item.stat().st_mtime)
    return latest


def _run_command(job: Job, scratch: Path, log: Path, sync_interval: float, back: list[str],
                 send_back: Callable[[], None]) -> int:
    """Run the job's command in ``scratch``; send its files back while it runs; return its code."""
    with open(log, 'a') as stream:
        # SIGTERM when the worker dies (its driver or node died): no orphaned trainer.
        proc = subprocess.Popen(list(job.argv), cwd=scratch, stdout=stream,
                                stderr=subprocess.STDOUT, preexec_fn=parent_death_signal())
    done = threading.Event()

    def sync() -> None:
        sent = 0.0
        while not done.wait(sync_interval):
            changed = _modified(scratch, back)
            if changed > sent:
                sent = changed
                send_back()

    syncer = threading.Thread(target=sync, daemon=True)
    syncer.start()
    code = proc.wait()
    done.set()
    syncer.join()
    return code


def _evaluate_here(job: Job, scratch: Path, log: Path) -> int:
    """
    Run an evaluator command in this worker: ``can_policy.cli.evaluate.main`` with its arguments.

    What ``python -m can_policy.cli.evaluate`` runs, without starting an interpreter and
    importing torch and MuJoCo again for each of the many short evaluations (a Ray worker runs
    one task at a time, so the working directory can be switched for it).
    """
    import contextlib
    from can_policy.cli import evaluate
    here = os.getcwd()
    with open(log, 'a') as stream, contextlib.redirect_stdout(stream), \
            contextlib.redirect_stderr(stream):
        os.chdir(scratch)
        try:
            return evaluate.main(list(job.argv[3:]))
        except SystemExit as exc:  # argparse
            return exc.code if isinstance(exc.code, int) else 1
        except Exception:  # what the interpreter would print before exiting 1
            traceback.print_exc()
            return 1
        finally:
            os.chdir(here)


def execute(job: Job, root: str, collector, sync_interval: float) -> dict:
    """
    Run one job on this node (the body of the Ray task); return where and how it ran.

    Raises JobFailed when the command exits non-zero (after its files went back).
    """
    import ray
    attempt = ray.get(collector.started.remote(job.name))
    node_root = Path(os.environ.get('CAN_FANOUT_ROOT') or root)
    if not node_root.is_dir():
        raise FanoutError(f'{job.name}: no repository at {node_root} on {socket.gethostname()} '
                          '(set CAN_FANOUT_ROOT where this node has it)')
    back = [*job.outputs, job.log]
    _remove_stale_scratch()
    scratch = Path(tempfile.mkdtemp(prefix=f'{SCRATCH_PREFIX}{os.getpid()}_'))
    try:
        mirror_root(node_root, scratch, job.private)
        unpack(ray.get(collector.fetch.remote([*job.inputs, *back])), scratch, [
            *job.inputs, *back])
        for path in [*job.outputs, job.log]:  # the folders the job writes into, as the driver has
            (scratch / path).parent.mkdir(parents=True, exist_ok=True)
        log = scratch / job.log
        node = {'node_id': ray.get_runtime_context().get_node_id(),
                'hostname': socket.gethostname()}
        start = time.monotonic()
        with open(log, 'a') as stream:
            stream.write(f'== attempt {attempt} on {node["hostname"]} (node '
                         f'{node["node_id"][:12]}): {job.command}\n')

        def send_back() -> None:
            ray.get(collector.store.remote(pack(scratch, back), back))

        if tuple(job.argv[:3]) == EVALUATE:
            code = _evaluate_here(job, scratch, log)
        else:
            code = _run_command(job, scratch, log, sync_interval, back, send_back)
        wall = time.monotonic() - start
        with open(log, 'a') as stream:
            stream.write(f'== exit {code} after {wall:.1f} s\n')
        send_back()
        if code != 0:
            tail = log.read_text().splitlines()[-4:-1]
            raise JobFailed(f'exit {code}: ' + ' | '.join(line.strip() for line in tail))
        return {**node, 'wall_s': wall, 'attempt': attempt}
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


# -- the driver ------------------------------------------------------------------------------
@dataclasses.dataclass
class Outcome:
    """What became of one job."""

    job: Job
    status: str
    """``done``, ``failed`` or ``skipped`` (done before, with the same command)."""
    node: dict = dataclasses.field(default_factory=dict)
    """Where it ran: node_id, address, hostname."""
    attempts: int = 0
    wall_s: float = 0.0
    error: str = ''


def _read_record(root: Path, job: Job) -> dict:
    try:
        return json.loads((root / job.record).read_text())
    except (OSError, ValueError):
        return {}


def _write_record(root: Path, outcome: Outcome) -> None:
    path = root / outcome.job.record
    path.parent.mkdir(parents=True, exist_ok=True)
    record = {'command': outcome.job.command, 'status': outcome.status, 'node': outcome.node,
              'attempts': outcome.attempts, 'wall_s': round(outcome.wall_s, 3),
              'outputs': list(outcome.job.outputs), 'error': outcome.error,
              'finished': datetime.datetime.now().astimezone().isoformat(timespec='seconds')}
    tmp = path.with_suffix('.tmp')
    tmp.write_text(json.dumps(record, indent=1) + '\n')
    os.replace(tmp, path)


def already_done(root: Path, job: Job) -> bool:
    """Return whether ``job``'s record says done with the same command and its outputs exist."""
    record = _read_record(root, job)
    return (record.get('status') == 'done' and record.get('command') == job.command
            and all((root / p).exists() for p in job.outputs))


def _one_line(exc: BaseException) -> str:
    import ray.exceptions
    if isinstance(exc, ray.exceptions.RayTaskError):
        cause = exc.cause if isinstance(exc.cause, BaseException) else exc
        return f'{type(cause).__name__}: {cause}'.splitlines()[0]
    return f'{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ""}'


def ray_environment(address: Optional[str]) -> None:
    """
    Set the environment Ray reads when it is imported; call it before ``import ray``.

    No usage statistics; for a local instance, token authentication with a token of this run
    only (without one, Ray would write and later reuse ~/.ray/auth_token).
    """
    os.environ.setdefault('RAY_USAGE_STATS_ENABLED', '0')
    auth = ('RAY_AUTH_TOKEN', 'RAY_AUTH_TOKEN_PATH', 'RAY_AUTH_MODE')
    if not address and not any(os.environ.get(k) for k in auth) and 'ray' not in sys.modules:
        os.environ['RAY_AUTH_MODE'] = 'token'
        os.environ['RAY_AUTH_TOKEN'] = secrets.token_hex(32)


def start_ray(address: Optional[str], num_cpus: Optional[int]) -> None:
    """Join the cluster at ``address``, or start a Ray instance on 127.0.0.1 here."""
    import ray
    if address:
        ray.init(address=address, log_to_driver=False, configure_logging=False)
    else:
        # 'local': a new instance even where a `ray start` cluster runs on this machine.
        ray.init(address='local', num_cpus=num_cpus or os.cpu_count(), include_dashboard=False,
                 log_to_driver=False, configure_logging=False, _node_ip_address='127.0.0.1')


def run_jobs(jobs: Sequence[Job], root: Path, address: Optional[str] = None,
             num_cpus: Optional[int] = None, retries: int = 1, sync_interval: float = 30.0,
             report: Callable[[str], None] = print, resume: bool = True) -> list[Outcome]:
    """
    Run ``jobs`` as Ray tasks; write their files and records under ``root``; return outcomes.

    With ``resume`` a job whose record says done with the same command is skipped; without,
    every job runs.
    """
    ray_environment(address)
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy
    root = Path(root).resolve()
    outcomes: dict[str, Outcome] = {}
    pending = []
    for job in jobs:
        if resume and already_done(root, job):
            outcomes[job.name] = Outcome(job, 'skipped')
            report(f'== {job.name}: done before (runs/fanout/{job.name}.json), skipped')
        else:
            pending.append(job)
    if not pending:
        return [outcomes[job.name] for job in jobs]
    start_ray(address, num_cpus)
    try:
        here = ray.get_runtime_context().get_node_id()
        collector: Any = ray.remote(Collector).options(
            num_cpus=0, scheduling_strategy=NodeAffinitySchedulingStrategy(here, soft=False)
        ).remote(str(root))
        task = ray.remote(execute)
        addresses = {n['NodeID']: n['NodeManagerAddress'] for n in ray.nodes() if n.get('Alive')}
        report(f'== {len(pending)} jobs on {len(addresses)} Ray node(s), '
               f'{ray.cluster_resources().get("CPU", 0):g} CPUs')
        refs = {}
        for job in pending:
            ref = task.options(num_cpus=1, max_retries=retries, retry_exceptions=[JobFailed],
                               scheduling_strategy='SPREAD').remote(
                job, str(root), collector, sync_interval)
            refs[ref] = job
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            job = refs.pop(ready[0])
            attempts: int = ray.get(collector.count.remote(job.name))
            try:
                info = ray.get(ready[0])
            except ray.exceptions.RayError as exc:
                outcome = Outcome(job, 'failed', attempts=attempts, error=_one_line(exc))
                report(f'== {job.name}: FAILED after {attempts} attempt(s): {outcome.error} '
                       f'(log: {job.log})')
            else:
                node = {'node_id': info['node_id'], 'hostname': info['hostname'],
                        'address': addresses.get(info['node_id'], '?')}
                outcome = Outcome(job, 'done', node, attempts, info['wall_s'])
                report(f'== {job.name}: done in {info["wall_s"]:.0f} s on {node["hostname"]} '
                       f'({node["address"]}, node {node["node_id"][:8]}), attempt '
                       f'{info["attempt"]} (log: {job.log})')
            _write_record(root, outcome)
            outcomes[job.name] = outcome
    finally:
        ray.shutdown()
    return [outcomes[job.name] for job in jobs]


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point: read command lines, run them as Ray tasks; 0 when every job is done."""
    parser = argparse.ArgumentParser(
        prog='fanout', description='Run trainer / evaluator commands (one per line) as Ray tasks.')
    parser.add_argument('commands', nargs='?', default='-',
                        help='file of command lines (default: standard input)')
    parser.add_argument('--address', default='',
                        help='Ray cluster to join (HEAD:PORT); default: a local Ray instance')
    parser.add_argument('--num-cpus', type=int, default=0,
                        help='CPUs of the local instance (default: all cores)')
    parser.add_argument('--retries', type=int, default=1, help='retries of a failed job')
    parser.add_argument('--sync-interval', type=float, default=30.0,
                        help="s between copies of a running job's files to the driver")
    parser.add_argument('--root', default='.', help='the repository root (default: .)')
    args = parser.parse_args(argv)
    root = Path(args.root)
    if not root.is_dir():
        print(f'fanout: no directory {root}', file=sys.stderr)
        return 2
    try:
        if args.commands == '-':
            jobs = read_commands(sys.stdin)
        else:
            with open(args.commands) as stream:
                jobs = read_commands(stream)
    except (OSError, FanoutError) as exc:
        print(f'fanout: {exc}', file=sys.stderr)
        return 2
    if not jobs:
        print('fanout: no job (expected one command per line)', file=sys.stderr)
        return 2
    try:
        outcomes = run_jobs(jobs, root, args.address or None, args.num_cpus or None,
                            args.retries, args.sync_interval,
                            report=lambda line: print(line, flush=True))
    except KeyboardInterrupt:
        print('fanout: interrupted; run the same command again to resume', file=sys.stderr)
        return 130
    except ConnectionError as exc:
        print(f'fanout: cannot reach the Ray cluster at {args.address}: {exc}', file=sys.stderr)
        return 2
    failed = [o.job.name for o in outcomes if o.status == 'failed']
    done = sum(o.status in ('done', 'skipped') for o in outcomes)
    print(f'fanout: {done} of {len(outcomes)} jobs done' +
          (f'; failed: {", ".join(failed)}' if failed else ''), flush=True)
    return 1 if failed else 0


if __name__ == '__main__':
    # Through the importable module, so Ray pickles the task by reference, not from __main__.
    from can_bringup.fanout import main as _main
    sys.exit(_main())
