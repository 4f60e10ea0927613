r"""
compose_up: run the services of a compose file as local processes, where no container runs.

    ./can-env ros2 run can_bringup compose_up                   # compose.yaml's default graph
    ./can-env ros2 run can_bringup compose_up --env-file deploy/door.env   # a graph variant
    ./can-env ros2 run can_bringup compose_up --exit-code-from sim   # a finite run ends it all
    ./can-env ros2 run can_bringup compose_up --dry-run         # print what would run

It reads the file the way ``docker compose up`` does and runs each service's ``command`` with
the same arguments and environment, on this machine:

* **Files and variables.** ``-f`` (default ``compose.yaml`` of the current directory) may be
  given several times; later files are merged over earlier ones (mappings key by key,
  ``environment`` by variable, ``volumes`` by target, ``depends_on`` by service, other values
  replaced; a key tagged ``!reset`` is removed, one tagged ``!override`` replaced whole).
  ``${VAR}``, ``$VAR``, ``${VAR:-default}``, ``${VAR-default}``, ``${VAR:?error}``,
  ``${VAR:+alt}`` and ``$$`` are interpolated from the current environment over
  ``--env-file`` (default ``.env`` of the project directory, if it exists), as compose does.
* **Environment.** Each child gets the current environment, then its ``env_file`` entries,
  then its ``environment`` (a bare ``KEY`` passes the current value through).
* **Paths.** The container's file system is mapped onto this one: the image's work directory
  (``x-compose-launcher: {container_root: /ws}`` in the file, default ``/ws``) is the project
  directory, and each bind mount ``SRC:DST`` maps ``DST`` to ``SRC`` (relative to the project
  directory; created if missing). ``working_dir`` and every argument that is an absolute path
  under the container root or a mount target go through that map; the default working
  directory is the project directory. Named volumes are not supported.
* **Commands.** ``ros2 run PKG EXE ARGS`` runs the executable that ros2run would
  (:func:`can_ros.run.find_executable`); any other command is looked up on the child's
  ``PATH``. A service's own ``entrypoint`` is prepended; the image's entrypoint (which only
  sources the ROS setup files) is not needed, since the launcher runs in that environment.
* **Selection.** Services without ``profiles`` always run; ``--profile P`` (or
  ``COMPOSE_PROFILES=P,Q``) adds those of profile P. Services named on the command line run
  with their dependencies, whatever their profiles.
* **Order.** A service starts once each of its ``depends_on`` has started
  (``service_started``) or exited with status 0 (``service_completed_successfully``);
  ``service_healthy`` is taken as started, since there are no health checks here.
* **Output.** Each line of a child's stdout and stderr is printed as ``NAME-1  | line``.
* **Stopping.** Ctrl-C (SIGINT) or SIGTERM stops every child: its ``stop_signal`` (SIGINT
  unless set) to its process group, SIGTERM after its ``stop_grace_period`` (``--timeout``,
  default 10 s), SIGKILL 2 s later. A second Ctrl-C kills at once.
* **Exit.** A service that exits non-zero stops the whole graph, and the launcher exits with
  that status (with ``--exit-code-from`` too, unlike docker compose, so a failure is never
  hidden). ``--abort-on-container-exit`` stops everything when any service exits;
  ``--exit-code-from S`` implies it and exits with S's status. Without either, the launcher
  ends when every service has exited. Interrupted: 128 + the signal number.

DDS stays on this machine: the launcher refuses to start a service whose environment does not
hold ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, unless ``--allow-network-discovery`` is given.
Run it through ``./can-env`` (``./can-env --isolated``: the whole graph in a private network
namespace).
"""

import argparse
import dataclasses
import json
import os
from pathlib import Path
import re
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
from typing import Any, Callable, Iterable, Mapping, Optional, TextIO

from can_bringup.supervise import parent_death_signal
from can_ros.run import ExecutableNotFound, find_executable
import yaml

DEFAULT_FILE = 'compose.yaml'
"""The compose file read when no -f is given (in the current directory)."""
LAUNCHER_KEY = 'x-compose-launcher'
"""Top-level extension key of the launcher's own settings (``container_root``)."""
DEFAULT_CONTAINER_ROOT = '/ws'
"""The image's work directory, which maps to the project directory."""
CONDITIONS = ('service_started', 'service_healthy', 'service_completed_successfully')
"""The ``depends_on`` conditions of the Compose Specification."""
KILL_AFTER_S = 2.0
"""After SIGTERM, wait this long before SIGKILL, s."""
LOCAL_DISCOVERY = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
"""The environment variable and value every service must have (see --allow-network-discovery)."""
EXIT_USAGE = 2
"""Exit status when the compose file cannot be run (nothing was started)."""


class ComposeError(Exception):
    """The compose file cannot be run locally; the text says why."""


# -- interpolation ---------------------------------------------------------------------------
_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')


def interpolate(text: str, env: Mapping[str, str]) -> str:
    """Expand compose variables in ``text`` (``${VAR:-default}``, ``$VAR``, ``$$``, ...)."""
    out = []
    i = 0
    while i < len(text):
        char = text[i]
        if char != '$' or i + 1 == len(text):
            out.append(char)
            i += 1
            continue
        nxt = text[i + 1]
        if nxt == '$':
            out.append('$')
            i += 2
        elif nxt == '{':
            end = _closing_brace(text, i + 1)
            out.append(_expand(text[i + 2:end], env))
            i = end + 1
        else:
            match = _NAME.match(text, i + 1)
            if match is None:
                out.append(char)
                i += 1
            else:
                out.append(env.get(match.group(), ''))
                i = match.end()
    return ''.join(out)


def _closing_brace(text: str, start: int) -> int:
    depth = 0
    for j in range(start, len(text)):
        if text[j] == '{':
            depth += 1
        elif text[j] == '}':
            depth -= 1
            if depth == 0:
                return j
    raise ComposeError(f'unterminated ${{ in {text!r}')


def _expand(inner: str, env: Mapping[str, str]) -> str:
    match = _NAME.match(inner)
    if match is None:
        raise ComposeError(f'invalid interpolation ${{{inner}}}')
    name, rest = match.group(), inner[match.end():]
    if not rest:
        return env.get(name, '')
    colon = rest.startswith(':')
    op, word = (rest[1:2], rest[2:]) if colon else (rest[0], rest[1:])
    if op not in '-?+' or not op:
        raise ComposeError(f'invalid interpolation ${{{inner}}}')
    value = env.get(name)
    missing = value is None or (colon and value == '')
    if op == '-':
        return interpolate(word, env) if missing else value
    if op == '+':
        return '' if missing else interpolate(word, env)
    if missing:
        raise ComposeError(f'required variable {name} is missing a value: '
                           f'{interpolate(word, env) or "unset"}')
    return value


def _interpolate_tree(node: Any, env: Mapping[str, str]) -> Any:
    if isinstance(node, str):
        return interpolate(node, env)
    if isinstance(node, list):
        return [_interpolate_tree(v, env) for v in node]
    if isinstance(node, dict):
        return {k: _interpolate_tree(v, env) for k, v in node.items()}
    return node


def read_env_file(path: Path) -> dict[str, str]:
    """Read a dotenv file: ``KEY=VALUE`` lines, ``#`` comments, optional quotes and export."""
    values = {}
    for number, raw in enumerate(path.read_text().splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith('#'):
            continue
        if line.startswith('export '):
            line = line[len('export '):].lstrip()
        key, sep, value = line.partition('=')
        key = key.strip()
        if not sep or not _NAME.fullmatch(key):
            raise ComposeError(f'{path}:{number}: not KEY=VALUE: {raw!r}')
        value = value.strip()
        if len(value) >= 2 and value[0] == value[-1] and value[0] in '\'"':
            value = value[1:-1]
        elif ' #' in value:
            value = value.split(' #', 1)[0].rstrip()
        values[key] = value
    return values


# -- loading and merging ----------------------------------------------------------------------
def _as_dict(value: Any, sep: str = '=') -> dict[str, Any]:
    """Normalize a compose list-or-dict (``environment``, ``depends_on``) to a dict."""
    if value is None:
        return {}
    if isinstance(value, dict):
        return dict(value)
    out: dict[str, Any] = {}
    for item in value:
        key, found, rest = str(item).partition(sep)
        out[key] = rest if found else None
    return out


def _volume_target(entry: Any) -> str:
    if isinstance(entry, dict):
        return str(entry.get('target', ''))
    parts = str(entry).split(':')
    return parts[1] if len(parts) > 1 else parts[0]


class _Reset:
    """A value tagged ``!reset``: the merge removes the key (Compose Specification, merge)."""


@dataclasses.dataclass(frozen=True)
class _Override:
    """A value tagged ``!override``: the merge replaces the value instead of merging it."""

    value: Any


class _ComposeLoader(yaml.SafeLoader):
    """The safe YAML loader with compose's ``!reset`` and ``!override`` tags."""


def _construct_override(loader: yaml.SafeLoader, node: yaml.Node) -> _Override:
    if isinstance(node, yaml.MappingNode):
        return _Override(loader.construct_mapping(node, deep=True))
    if isinstance(node, yaml.SequenceNode):
        return _Override(loader.construct_sequence(node, deep=True))
    return _Override(loader.construct_scalar(node))


_ComposeLoader.add_constructor('!reset', lambda loader, node: _Reset())
_ComposeLoader.add_constructor('!override', _construct_override)


def _merge_service(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in over.items():
        if isinstance(value, _Reset):
            merged.pop(key, None)
        elif isinstance(value, _Override):
            merged[key] = value.value
        elif key not in merged:
            merged[key] = value
        elif key in ('environment', 'labels'):
            merged[key] = {**_as_dict(merged[key]), **_as_dict(value)}
        elif key == 'depends_on':
            deps = {k: v or {'condition': 'service_started'}
                    for k, v in _as_dict(merged[key], sep='\0').items()}
            deps.update({k: v or {'condition': 'service_started'}
                         for k, v in _as_dict(value, sep='\0').items()})
            merged[key] = deps
        elif key == 'volumes':
            by_target = {_volume_target(v): v for v in merged[key]}
            by_target.update({_volume_target(v): v for v in value})
            merged[key] = list(by_target.values())
        elif isinstance(merged[key], dict) and isinstance(value, dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return merged


def merge_documents(documents: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """Merge compose documents as ``docker compose -f a -f b`` does (the subset used here)."""
    merged: dict[str, Any] = {}
    for doc in documents:
        for key, value in doc.items():
            if key == 'services':
                services = dict(merged.get('services') or {})
                for name, service in (value or {}).items():
                    services[name] = _merge_service(services.get(name, {}), service or {})
                merged['services'] = services
            elif isinstance(value, dict) and isinstance(merged.get(key), dict):
                merged[key] = {**merged[key], **value}
            else:
                merged[key] = value
    return merged


@dataclasses.dataclass(frozen=True)
class Project:
    """A compose project: its directory, merged and interpolated model, and variables."""

    directory: Path
    """The project directory: relative paths of the files resolve against it."""
    files: tuple[Path, ...]
    """The compose files, in merge order."""
    model: dict[str, Any]
    """The merged model after interpolation (what ``docker compose config`` prints)."""
    variables: dict[str, str]
    """The interpolation variables: the environment over the env file."""

    @property
    def services(self) -> dict[str, dict[str, Any]]:
        """Return the services by name, in file order."""
        return self.model.get('services') or {}

    @property
    def container_root(self) -> str:
        """Return the container path that maps to the project directory."""
        settings = self.model.get(LAUNCHER_KEY) or {}
        return str(settings.get('container_root', DEFAULT_CONTAINER_ROOT)).rstrip('/') or '/'


def load_documents(files: Iterable[Path]) -> list[dict[str, Any]]:
    """Read each compose file as YAML (anchors, ``<<`` merge keys, ``!reset``, ``!override``)."""
    documents = []
    for path in files:
        try:
            doc = yaml.load(path.read_text(), Loader=_ComposeLoader)  # noqa: S506 (safe loader)
        except (OSError, yaml.YAMLError) as exc:
            raise ComposeError(f'cannot read {path}: {exc}') from None
        if not isinstance(doc, dict):
            raise ComposeError(f'{path} is not a compose file (top level is not a mapping)')
        documents.append(doc)
    return documents


def load_project(files: Iterable[os.PathLike] = (),
                 project_directory: Optional[os.PathLike] = None,
                 env_file: Optional[os.PathLike] = None,
                 environ: Optional[Mapping[str, str]] = None) -> Project:
    """Read, merge and interpolate the compose files; the environment defaults to os.environ."""
    environ = dict(os.environ if environ is None else environ)
    paths = [Path(f).resolve() for f in files] or [Path.cwd().resolve() / DEFAULT_FILE]
    for path in paths:
        if not path.is_file():
            raise ComposeError(f'no compose file {path}')
    directory = Path(project_directory).resolve() if project_directory else paths[0].parent
    variables: dict[str, str] = {}
    if env_file is not None:
        env_path = Path(env_file).resolve()
        if not env_path.is_file():
            raise ComposeError(f'no env file {env_path}')
        variables.update(read_env_file(env_path))
    elif (directory / '.env').is_file():
        variables.update(read_env_file(directory / '.env'))
    variables.update(environ)  # the shell's variables win over the env file's, as in compose
    model = _interpolate_tree(merge_documents(load_documents(paths)), variables)
    if not isinstance(model.get('services'), dict) or not model['services']:
        raise ComposeError(f'{paths[0]} defines no services')
    return Project(directory=directory, files=tuple(paths), model=model, variables=variables)


# -- planning ---------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ServicePlan:
    """One service as a local process: what runs, where, with which environment."""

    name: str
    """Service name."""
    argv: tuple[str, ...]
    """The command with ``ros2 run PKG EXE`` resolved to the executable's path."""
    command: tuple[str, ...]
    """The command as the compose file gives it (after interpolation)."""
    cwd: Path
    """Working directory: ``working_dir`` mapped onto this machine."""
    env: dict[str, str]
    """The full environment of the child."""
    depends_on: dict[str, str]
    """Services this one waits for, and the condition of each."""
    mounts: tuple[tuple[str, Path], ...]
    """Bind mounts as (container path, local path), longest container path first."""
    stop_signal: int
    """Signal that asks the service to stop."""
    stop_grace_s: float
    """How long to wait after the stop signal before SIGTERM, s."""

    @property
    def label(self) -> str:
        """Return the name that prefixes the service's output (``NAME-1``, as compose)."""
        return f'{self.name}-1'

    def map_path(self, container_path: str) -> Path:
        """Return the local path of a container path (the mounts, then the container root)."""
        return _map_path(container_path, self.mounts)


def _map_path(container_path: str, mounts: Iterable[tuple[str, Path]]) -> Path:
    path = '/' + container_path.strip('/')
    for target, source in mounts:
        if path == target or path.startswith(target.rstrip('/') + '/'):
            rest = path[len(target):].lstrip('/')
            return source / rest if rest else source
    raise ComposeError(f'container path {container_path} is outside the container root and '
                       'every bind mount')


def _map_argument(arg: str, mounts: Iterable[tuple[str, Path]]) -> str:
    """Map an argument that is a path in the container root or a mount; keep any other."""
    for target, _ in mounts:
        if arg == target or arg.startswith(target.rstrip('/') + '/'):
            return str(_map_path(arg, mounts))
    return arg


def _parse_duration(text: Any) -> float:
    """Parse a compose duration ('10s', '1m30s', '500ms', or a number of seconds)."""
    if isinstance(text, (int, float)):
        return float(text)
    units = {'h': 3600.0, 'm': 60.0, 's': 1.0, 'ms': 1e-3, 'us': 1e-6}
    parts = re.findall(r'(\d+(?:\.\d+)?)(ms|us|h|m|s)', str(text))
    if not parts or ''.join(n + u for n, u in parts) != str(text).strip():
        raise ComposeError(f'invalid duration {text!r}')
    return sum(float(n) * units[u] for n, u in parts)


def _signal_number(name: Any) -> int:
    text = str(name).upper()
    text = text if text.startswith('SIG') else 'SIG' + text
    try:
        return int(getattr(signal, text))
    except AttributeError:
        raise ComposeError(f'unknown stop_signal {name!r}') from None


def _split_command(value: Any, what: str, name: str) -> list[str]:
    if value is None:
        return []
    if isinstance(value, str):
        return shlex.split(value)
    if isinstance(value, list):
        return [str(v) for v in value]
    raise ComposeError(f'service {name}: {what} must be a string or a list')


def resolve_argv(command: list[str], env: Mapping[str, str],
                 find: Callable[[str, str], str] = find_executable) -> list[str]:
    """Resolve ``ros2 run PKG EXE ARGS`` to the executable ros2run runs, else look on PATH."""
    if command[:2] == ['ros2', 'run']:
        if len(command) < 4:
            raise ComposeError(f'"ros2 run" needs a package and an executable: {command}')
        try:
            return [find(command[2], command[3]), *command[4:]]
        except ExecutableNotFound as exc:
            raise ComposeError(str(exc)) from None
    if '/' in command[0]:
        return list(command)
    found = shutil.which(command[0], path=env.get('PATH', os.defpath))
    if found is None:
        raise ComposeError(f'{command[0]!r} is not on PATH')
    return [found, *command[1:]]


def plan_service(project: Project, name: str, environ: Optional[Mapping[str, str]] = None,
                 default_grace_s: float = 10.0) -> ServicePlan:
    """Turn one service of the project into a ServicePlan; raise ComposeError."""
    service = project.services.get(name)
    if service is None:
        raise ComposeError(f'no service {name!r} (services: {", ".join(project.services)})')
    environ = dict(os.environ if environ is None else environ)
    mounts = []
    for entry in service.get('volumes') or []:
        if isinstance(entry, dict):
            kind, source, target = entry.get('type'), entry.get('source'), entry.get('target')
        else:
            parts = str(entry).split(':')
            if len(parts) == 1:
                raise ComposeError(f'service {name}: anonymous volume {entry!r} is not supported')
            source, target = parts[0], parts[1]
            kind = 'bind' if source.startswith(('.', '/', '~')) else 'volume'
        if kind != 'bind' or not source or not target:
            raise ComposeError(f'service {name}: only bind mounts are supported, not {entry!r}')
        local = Path(os.path.expanduser(source))
        mounts.append(('/' + str(target).strip('/'), (project.directory / local).resolve()))
    mounts.append((project.container_root, project.directory))
    mounts.sort(key=lambda m: len(m[0]), reverse=True)

    env = dict(environ)
    env_files = service.get('env_file') or []
    for entry in [env_files] if isinstance(env_files, (str, dict)) else env_files:
        path = entry.get('path') if isinstance(entry, dict) else entry
        required = entry.get('required', True) if isinstance(entry, dict) else True
        full = project.directory / str(path)
        if full.is_file():
            env.update(read_env_file(full))
        elif required:
            raise ComposeError(f'service {name}: no env_file {full}')
    for key, value in _as_dict(service.get('environment')).items():
        if value is None:
            if key in environ:
                env[key] = environ[key]
            else:
                env.pop(key, None)
        else:
            env[key] = str(value).lower() if isinstance(value, bool) else str(value)

    command = (_split_command(service.get('entrypoint'), 'entrypoint', name)
               + _split_command(service.get('command'), 'command', name))
    if not command:
        raise ComposeError(f'service {name} has no command (the image default is not known '
                           'here)')
    cwd = _map_path(service['working_dir'], mounts) if service.get('working_dir') \
        else project.directory
    depends = {}
    for dep, spec in _as_dict(service.get('depends_on'), sep='\0').items():
        condition = (spec or {}).get('condition', 'service_started')
        if condition not in CONDITIONS:
            raise ComposeError(f'service {name}: unknown depends_on condition {condition!r}')
        depends[dep] = condition
    grace = service.get('stop_grace_period')
    argv = resolve_argv(command, env)
    argv[1:] = [_map_argument(arg, mounts) for arg in argv[1:]]
    return ServicePlan(
        name=name, argv=tuple(argv), command=tuple(command), cwd=cwd,
        env=env, depends_on=depends, mounts=tuple(mounts),
        stop_signal=_signal_number(service.get('stop_signal', 'SIGINT')),
        stop_grace_s=default_grace_s if grace is None else _parse_duration(grace))


def active_profiles(project: Project, profiles: Iterable[str] = ()) -> tuple[str, ...]:
    """Return the given profiles, else those of COMPOSE_PROFILES (environment or env file)."""
    chosen = [p for p in profiles if p]
    if not chosen:
        chosen = [p.strip() for p in project.variables.get('COMPOSE_PROFILES', '').split(',')]
    return tuple(p for p in chosen if p)


def select_services(project: Project, profiles: Iterable[str] = (),
                    names: Iterable[str] = ()) -> list[str]:
    """Return the services to run in start order (dependencies first); raise ComposeError."""
    services = project.services
    profiles = set(profiles)
    names = list(names)
    for name in names:
        if name not in services:
            raise ComposeError(f'no service {name!r} (services: {", ".join(services)})')

    def enabled(name: str) -> bool:
        own = services[name].get('profiles') or []
        return not own or bool(profiles & set(own))

    def deps(name: str) -> list[str]:
        return list(_as_dict(services[name].get('depends_on'), sep='\0'))

    if names:
        wanted, stack = set(), list(names)
        while stack:
            name = stack.pop()
            if name in wanted:
                continue
            if name not in services:
                raise ComposeError(f'a service depends on undefined service {name!r}')
            wanted.add(name)
            stack.extend(deps(name))
    else:
        wanted = {name for name in services if enabled(name)}
        for name in sorted(wanted):
            for dep in deps(name):
                if dep not in services:
                    raise ComposeError(f'service {name} depends on undefined service {dep!r}')
                if dep not in wanted:
                    raise ComposeError(f'service {name} depends on {dep}, which is not enabled '
                                       f'(profiles {services[dep].get("profiles")})')
    # Kahn's algorithm in layers: first every service without dependencies (in file order),
    # then those whose dependencies all came before, and so on.
    order: list[str] = []
    left = [name for name in services if name in wanted]
    while left:
        layer = [name for name in left if all(dep in order for dep in deps(name))]
        if not layer:
            raise ComposeError(f'dependency cycle among services {", ".join(left)}')
        order.extend(layer)
        left = [name for name in left if name not in layer]
    return order


def check_local_discovery(plans: Iterable[ServicePlan]) -> None:
    """Raise ComposeError unless every service keeps DDS discovery on this host."""
    key, want = LOCAL_DISCOVERY
    bad = [f'{p.name} ({key}={p.env.get(key, "unset")})' for p in plans if p.env.get(key) != want]
    if bad:
        raise ComposeError(
            f'refusing to start services whose DDS discovery could leave this machine: '
            f'{", ".join(bad)}. Set {key}={want} (run through ./can-env), or pass '
            '--allow-network-discovery')


# -- running ----------------------------------------------------------------------------------
def _status(returncode: int) -> int:
    """Return a process's exit status as a shell reports it (128 + N when killed by signal N)."""
    return 128 - returncode if returncode < 0 else returncode


class Launcher:
    """Start the planned services in order, print their output, stop them all together."""

    def __init__(self, plans: list[ServicePlan], abort_on_exit: bool = False,
                 exit_code_from: str = '', out: TextIO = sys.stdout) -> None:
        if not plans:
            raise ComposeError('no service to run (every service is in an inactive profile)')
        self.plans = {p.name: p for p in plans}
        self.order = [p.name for p in plans]
        self.abort_on_exit = abort_on_exit or bool(exit_code_from)
        self.exit_code_from = exit_code_from
        if exit_code_from and exit_code_from not in self.plans:
            raise ComposeError(f'--exit-code-from {exit_code_from}: not a selected service')
        self.out = out
        self.width = max(len(p.label) for p in plans)
        self.procs: dict[str, subprocess.Popen] = {}
        self.pumps: dict[str, threading.Thread] = {}
        self.codes: dict[str, int] = {}
        self.failure: Optional[tuple[str, int]] = None
        self.signals: list[int] = []
        self.stopping = False
        self.stop_sent: dict[str, float] = {}
        self.term_sent: dict[str, float] = {}
        self.wake = threading.Event()
        self.lock = threading.Lock()

    # -- output --------------------------------------------------------------------------
    def say(self, text: str) -> None:
        """Print one line of the launcher's own."""
        with self.lock:
            self.out.write(text + '\n')
            self.out.flush()

    def _pump(self, plan: ServicePlan, stream: TextIO) -> None:
        prefix = plan.label.ljust(self.width) + '  | '
        for line in stream:
            with self.lock:
                self.out.write(prefix + line.rstrip('\n') + '\n')
                self.out.flush()
        stream.close()
        self.wake.set()

    # -- processes -------------------------------------------------------------------------
    def start(self, name: str) -> None:
        """Start one service as a child in its own process group."""
        plan = self.plans[name]
        try:
            for _, source in plan.mounts:  # docker creates a missing bind-mount source too
                source.mkdir(parents=True, exist_ok=True)
            proc = subprocess.Popen(
                list(plan.argv), cwd=plan.cwd, env=plan.env, stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, errors='replace',
                bufsize=1, start_new_session=True, preexec_fn=parent_death_signal())
        except OSError as exc:
            self.say(f'{plan.label} failed to start: {exc}')
            self.codes[name] = 127
            self._on_exit(name, 127)
            return
        self.procs[name] = proc
        pump = threading.Thread(target=self._pump, args=(plan, proc.stdout), daemon=True)
        pump.start()
        self.pumps[name] = pump

    def _signal(self, name: str, signum: int) -> None:
        proc = self.procs[name]
        try:
            os.killpg(proc.pid, signum)
        except ProcessLookupError:
            pass

    def _ready(self, name: str) -> bool:
        for dep, condition in self.plans[name].depends_on.items():
            if condition == 'service_completed_successfully':
                if self.codes.get(dep) != 0:
                    return False
            elif dep not in self.procs and dep not in self.codes:
                return False
        return True

    def _on_exit(self, name: str, status: int) -> None:
        self.say(f'{self.plans[name].label} exited with code {status}')
        if self.stopping:
            return
        if status != 0:
            self.failure = (name, status)
            self.begin_stop(f'{self.plans[name].label} failed')
        elif self.abort_on_exit:
            self.begin_stop(f'{self.plans[name].label} exited')

    def begin_stop(self, reason: str) -> None:
        """Stop every running service (stop signal, then SIGTERM, then SIGKILL)."""
        if not self.stopping:
            self.stopping = True
            self.say(f'Stopping ({reason})...')

    def _stop_step(self, now: float) -> None:
        for name in reversed(self.order):
            if name not in self.procs or name in self.codes:
                continue
            plan = self.plans[name]
            if name not in self.stop_sent:
                self.stop_sent[name] = now
                self._signal(name, plan.stop_signal)
            elif name not in self.term_sent and now - self.stop_sent[name] > plan.stop_grace_s:
                self.term_sent[name] = now
                self.say(f'{plan.label} did not stop in {plan.stop_grace_s:g} s: SIGTERM')
                self._signal(name, signal.SIGTERM)
            elif name in self.term_sent and now - self.term_sent[name] > KILL_AFTER_S:
                self._signal(name, signal.SIGKILL)

    def on_signal(self, signum: int, frame: Any) -> None:
        """Ctrl-C or SIGTERM: stop the graph; a second Ctrl-C kills every child at once."""
        self.signals.append(signum)
        if len(self.signals) > 1:
            for name in self.procs:
                if name not in self.codes:
                    self._signal(name, signal.SIGKILL)
        self.wake.set()

    def run(self) -> int:
        """Run the graph until it ends; return the launcher's exit status."""
        self.say('Attaching to ' + ', '.join(self.plans[n].label for n in self.order))
        pending = list(self.order)
        while True:
            if self.signals and not self.stopping:
                self.begin_stop(f'{signal.Signals(self.signals[0]).name}; press Ctrl+C '
                                'again to force')
            for name, proc in list(self.procs.items()):
                if name not in self.codes and proc.poll() is not None:
                    self.pumps[name].join(timeout=1.0)
                    self.codes[name] = _status(proc.returncode)
                    self._on_exit(name, self.codes[name])
            if self.stopping:
                pending.clear()
                self._stop_step(time.monotonic())
            for name in list(pending):
                if self._ready(name):
                    pending.remove(name)
                    self.start(name)
                elif any(self.codes.get(d, 0) != 0 for d in self.plans[name].depends_on):
                    pending.remove(name)  # a dependency failed: this one never starts
            running = [n for n in self.procs if n not in self.codes]
            if not running and (self.stopping or not pending):
                break
            if not running and pending:
                raise ComposeError(f'services {pending} wait for dependencies that never '
                                   'complete')
            self.wake.wait(0.1)
            self.wake.clear()
        return self.result()

    def result(self) -> int:
        """Exit status: a failure's, else 128 + signal, else --exit-code-from's, else 0."""
        if self.failure is not None:
            return self.failure[1] or 1
        if self.signals:
            return 128 + self.signals[0]
        if self.exit_code_from:
            return self.codes.get(self.exit_code_from, 1)
        return 0


# -- command line -----------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of compose_up (a subset of ``docker compose up``)."""
    parser = argparse.ArgumentParser(
        prog='compose_up', description='Run the services of a compose file as local '
        'processes, as `docker compose up` would run them in containers.')
    parser.add_argument('services', nargs='*', metavar='SERVICE',
                        help='services to run, with their dependencies (default: all enabled)')
    parser.add_argument('-f', '--file', action='append', default=[], dest='files',
                        help=f'compose file; several are merged in order (default: '
                        f'{DEFAULT_FILE})')
    parser.add_argument('--project-directory', help="default: the first file's directory")
    parser.add_argument('--env-file', help='variables for interpolation (default: .env of the '
                        'project directory, if it exists)')
    parser.add_argument('--profile', action='append', default=[],
                        help='enable the services of this profile (default: COMPOSE_PROFILES)')
    parser.add_argument('--abort-on-container-exit', action='store_true',
                        help='stop every service when any exits')
    parser.add_argument('--exit-code-from', default='', metavar='SERVICE',
                        help="exit with this service's status; implies "
                        '--abort-on-container-exit')
    parser.add_argument('-t', '--timeout', type=float, default=10.0,
                        help='seconds between the stop signal and SIGTERM (default: 10), unless '
                        'a service sets stop_grace_period')
    parser.add_argument('--allow-network-discovery', action='store_true',
                        help=f'start services without {"=".join(LOCAL_DISCOVERY)}')
    parser.add_argument('--dry-run', action='store_true',
                        help="print each service's command, directory and environment "
                        'changes as JSON, and start nothing')
    return parser


def make_plans(args: argparse.Namespace,
               environ: Optional[Mapping[str, str]] = None) -> list[ServicePlan]:
    """Load the project of the parsed arguments and plan its selected services."""
    environ = dict(os.environ if environ is None else environ)
    project = load_project(args.files, args.project_directory, args.env_file, environ)
    names = select_services(project, active_profiles(project, args.profile), args.services)
    return [plan_service(project, name, environ, args.timeout) for name in names]


def _dry_run(plans: list[ServicePlan], environ: Mapping[str, str]) -> str:
    return json.dumps([{
        'service': p.name, 'argv': list(p.argv), 'cwd': str(p.cwd),
        'depends_on': p.depends_on,
        'environment': {k: v for k, v in sorted(p.env.items()) if environ.get(k) != v},
    } for p in plans], indent=2)


def main(argv: Optional[list[str]] = None) -> int:
    """Entry point of ``compose_up``."""
    args = build_parser().parse_args(argv)
    try:
        plans = make_plans(args)
        if args.dry_run:
            print(_dry_run(plans, os.environ))
            return 0
        if not args.allow_network_discovery:
            check_local_discovery(plans)
        launcher = Launcher(plans, args.abort_on_container_exit, args.exit_code_from)
    except ComposeError as exc:
        print(f'compose_up: {exc}', file=sys.stderr)
        return EXIT_USAGE
    previous = {s: signal.signal(s, launcher.on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return launcher.run()
    except ComposeError as exc:
        print(f'compose_up: {exc}', file=sys.stderr)
        return EXIT_USAGE
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


if __name__ == '__main__':
    sys.exit(main())
