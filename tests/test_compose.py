"""
compose.yaml and its local launcher (compose_up).

The file must be valid Compose (the Compose Specification's JSON schema, vendored in
tests/data), every service's command must resolve here as it would in the image, the graph
variants of deploy/*.env must be wired end to end, and the launcher must run the graph: a
finite lockstep run ends everything with status 0, a failing node brings everything down.
"""

import json
import os
import pathlib
import random
import re
import signal
import subprocess
import sys
import textwrap
import time

from can_bringup import compose_launcher as cl
from can_bringup.demo import read_episodes
from can_bringup.graph import cascade, module_node_name, NAMESPACE, parameter_text
from can_policy.model.inference import load_numpy_module, NumpyCascade
from can_sim.env import make_env
from can_sim.task import TaskSpec
import jsonschema
from modules_fixture import random_module
import pytest
import rosproc
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
COMPOSE = ROOT / 'compose.yaml'
MODELS = ROOT / 'can_policy' / 'models'
SCHEMA = ROOT / 'tests' / 'data' / 'compose_spec.json'
VARIANTS = [None, *sorted((ROOT / 'deploy').glob('*.env'))]
"""The default graph and every env file of deploy/ (a graph variant each)."""
MODULE_VARIABLES = {'reach': 'CAN_BASE_MODULE', 'obstacle': 'CAN_OBSTACLE_MODULE',
                    'door': 'CAN_DOOR_MODULE', 'speed_limit': 'CAN_SPEED_LIMIT_MODULE'}
"""The compose variable that names each kind's module."""


def _variant_id(env_file):
    return 'default' if env_file is None else env_file.stem


def _plans(env_file=None, environ=None):
    environ = dict(os.environ if environ is None else environ)
    project = cl.load_project([COMPOSE], env_file=env_file, environ=environ)
    names = cl.select_services(project, cl.active_profiles(project))
    return {name: cl.plan_service(project, name, environ) for name in names}


def _ros_args(argv):
    """Return (remaps, params, params files) of a ROS command line."""
    remaps, params, files = {}, {}, []
    args = list(argv)
    for flag, value in zip(args, args[1:]):
        if flag == '-r':
            key, _, target = value.partition(':=')
            remaps[key] = target
        elif flag == '-p':
            key, _, target = value.partition(':=')
            params[key] = target
        elif flag == '--params-file':
            files.append(value)
    return remaps, params, files


# -- the file ---------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def validator():
    schema = json.loads(SCHEMA.read_text())
    # The file names draft 2019-09 by a URI that jsonschema does not know (http, trailing #).
    assert schema['$schema'].startswith('http://json-schema.org/draft/2019-09/')
    jsonschema.Draft201909Validator.check_schema(schema)
    return jsonschema.Draft201909Validator(schema)


def test_compose_file_is_valid_compose(validator):
    raw = yaml.safe_load(COMPOSE.read_text())
    errors = sorted(validator.iter_errors(raw), key=str)
    assert not errors, '\n'.join(f'{list(e.path)}: {e.message}' for e in errors)
    for env_file in VARIANTS:  # and after interpolation, which is what compose validates
        model = cl.load_project([COMPOSE], env_file=env_file).model
        assert not list(validator.iter_errors(model)), _variant_id(env_file)


def test_the_schema_rejects_what_compose_rejects(validator):
    raw = yaml.safe_load(COMPOSE.read_text())
    raw['services']['sim']['comand'] = raw['services']['sim'].pop('command')
    assert any("'comand'" in e.message for e in validator.iter_errors(raw))
    raw = yaml.safe_load(COMPOSE.read_text())
    raw['services']['sim']['depends_on']['base']['condition'] = 'service_ready'
    assert list(validator.iter_errors(raw))


def test_shared_settings_live_in_one_place():
    raw = yaml.safe_load(COMPOSE.read_text())
    shared = raw['x-can-node']
    for name, service in raw['services'].items():
        assert service['environment'] == shared['environment'], name
        assert service['network_mode'] == 'host' and service['image'] == shared['image'], name
    text = COMPOSE.read_text()
    for key in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'RMW_IMPLEMENTATION'):
        assert len(re.findall(rf'^\s+{key}:', text, re.MULTILINE)) == 1, key
    assert text.count(':/ws/bags') == 1  # the bags volume


@pytest.mark.parametrize('env_file', VARIANTS, ids=_variant_id)
def test_every_command_resolves_with_its_parameter_files(env_file):
    plans = _plans(env_file)
    assert {'sim', 'base', 'obstacle_0', 'recorder'} <= set(plans)
    for name, plan in plans.items():
        assert plan.command[:2] == ('ros2', 'run'), name
        package, executable = plan.command[2:4]
        assert plan.argv[0] == rosproc.executable(package, executable), name
        if executable == 'train':
            continue
        remaps, _, files = _ros_args(plan.argv)
        assert files, f'{name} has no parameter file'
        node = f'{remaps.get("__ns", "")}/{remaps.get("__node", executable)}'
        for path in files:
            full = plan.cwd / path
            assert full.is_file(), f'{name}: no parameter file {full}'
            assert full.is_relative_to(ROOT / 'deploy'), full
            keys = yaml.safe_load(full.read_text())
            # A key must name the node fully: `sim_node:` would not match /can/sim_node.
            assert node in keys, f'{name}: {path} has no section {node} (has {list(keys)})'


def test_the_trainer_is_a_profile_and_resolves():
    project = cl.load_project([COMPOSE], environ=os.environ)
    assert 'trainer' not in cl.select_services(project)
    assert 'trainer' in cl.select_services(project, ['train'])
    plan = cl.plan_service(project, 'trainer', os.environ)
    assert plan.argv[0] == rosproc.executable('can_policy', 'train')
    assert plan.map_path('/ws/runs') == ROOT / 'runs'
    assert '--task' in plan.argv and '--out-dir' in plan.argv


@pytest.mark.parametrize('env_file', VARIANTS, ids=_variant_id)
def test_each_variant_is_one_connected_chain(env_file):
    plans = _plans(env_file)
    modules = {n: _ros_args(p.argv) for n, p in plans.items()
               if p.command[3] == 'attribute_node'}
    outputs = {remaps['action_out']: name for name, (remaps, _, _) in modules.items()}
    sim_remaps, sim_params, _ = _ros_args(plans['sim'].argv)
    # Walk back from sim's action input to the base: every module exactly once.
    chain, topic = [], sim_remaps['action']
    while topic in outputs:
        name = outputs.pop(topic)
        chain.append(name)
        topic = modules[name][0].get('action_in')
    assert not outputs, f'modules not on the chain: {sorted(outputs.values())}'
    assert chain[-1] == 'base' and topic is None
    task = sim_params['task']
    kinds = task.split(':')[1].split('+')[1:]
    instances = [f'{k}_{kinds[:i].count(k)}' for i, k in enumerate(kinds)]
    assert sorted(chain[:-1]) == sorted(instances), task
    # The modules and the recorder subscribe to state/robot before sim starts.
    assert int(sim_params['min_subscribers']) == len(chain) + ('recorder' in plans)


@pytest.mark.parametrize('env_file', VARIANTS, ids=_variant_id)
def test_compose_is_the_graph_description(env_file):
    # compose.yaml with its own defaults (no CAN_* variable from the caller's environment).
    plans = _plans(env_file, {k: v for k, v in os.environ.items() if not k.startswith('CAN_')})
    task = _ros_args(plans['sim'].argv)[1]['task']
    modules = {inst: _ros_args(plans[module_node_name(inst)].argv)[1]['module']
               for inst in TaskSpec.parse(task).instances}
    graph = cascade(task, modules, NAMESPACE, recorder='recorder' in plans)
    services = {'sim' if node.name == 'sim_node' else node.name: node for node in graph.nodes}
    assert set(plans) - {'trainer'} == set(services)
    for service, node in services.items():
        plan = plans[service]
        assert tuple(plan.command[2:4]) == (node.package, node.executable), service
        remaps, params, files = _ros_args(plan.argv)
        assert remaps.pop('__ns') == graph.namespace, service
        assert remaps.pop('__node', node.executable) == node.name, service
        assert remaps == dict(node.remaps), service
        effective = {}
        for path in files:
            sections = yaml.safe_load((plan.cwd / path).read_text())
            effective.update(sections[f'{graph.namespace}/{node.name}']['ros__parameters'])
        effective = {k: parameter_text(v) for k, v in effective.items()} | params
        for key, value in node.parameters:
            assert effective.get(key) == parameter_text(value), (service, key)


# -- the launcher, on plain processes ---------------------------------------------------------
def _write_compose(tmp_path, services, name='compose.yaml'):
    path = tmp_path / name
    path.write_text(yaml.safe_dump({'services': services}, sort_keys=False))
    return path


def _py(code):
    return [sys.executable, '-c', textwrap.dedent(code)]


def _launch(*args, env=None, timeout=60):
    exe = rosproc.executable('can_bringup', 'compose_up')
    proc = subprocess.Popen([exe, *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env)
    start = time.monotonic()
    code, out, _ = rosproc.finish(proc, timeout=timeout)
    return code, out, time.monotonic() - start


def test_interpolation_follows_compose():
    env = {'A': 'a', 'E': ''}
    cases = {'${A}': 'a', '$A-x': 'a-x', '${B:-d}': 'd', '${E:-d}': 'd', '${E-d}': '',
             '${B-d}': 'd', '${A:+alt}': 'alt', '${B:+alt}': '', '$$A': '$A',
             '${B:-${A}/x}': 'a/x', 'no $ sign': 'no $ sign', '${A:?must}': 'a'}
    for text, want in cases.items():
        assert cl.interpolate(text, env) == want, text
    with pytest.raises(cl.ComposeError, match='B is missing'):
        cl.interpolate('${B:?set B}', env)


def test_profiles_and_named_services_select_like_compose(tmp_path):
    path = _write_compose(tmp_path, {
        'a': {'command': 'true'},
        'b': {'command': 'true', 'profiles': ['p'], 'depends_on': ['a']},
        'c': {'command': 'true', 'profiles': ['q'], 'depends_on': ['b']},
    })
    project = cl.load_project([path], environ={})
    assert cl.select_services(project) == ['a']
    assert cl.select_services(project, ['p']) == ['a', 'b']
    assert cl.select_services(project, names=['c']) == ['a', 'b', 'c']
    with pytest.raises(cl.ComposeError, match='not enabled'):
        cl.select_services(project, ['q'])
    project = cl.load_project([path], environ={'COMPOSE_PROFILES': 'p,q'})
    assert cl.select_services(project, cl.active_profiles(project)) == ['a', 'b', 'c']


def test_override_files_merge_and_paths_map(tmp_path):
    base = _write_compose(tmp_path, {'s': {
        'command': 'true', 'working_dir': '/ws/data/in', 'volumes': ['./data:/ws/data'],
        'environment': {'X': '1', 'Y': '2'}, 'env_file': 'vars.env'}})
    over = _write_compose(tmp_path, {'s': {
        'environment': ['Y=3', 'PASS'], 'volumes': ['./other:/ws/data']}}, 'over.yaml')
    (tmp_path / 'vars.env').write_text('# comment\nZ="quoted"\nX=from_file\n')
    project = cl.load_project([base, over], environ={})
    plan = cl.plan_service(project, 's', {'PATH': os.environ['PATH'], 'PASS': 'p'})
    assert plan.cwd == tmp_path / 'other' / 'in'
    assert plan.map_path('/ws/file') == tmp_path / 'file'
    assert (plan.env['X'], plan.env['Y'], plan.env['Z'], plan.env['PASS']) == \
        ('1', '3', 'quoted', 'p')
    with pytest.raises(cl.ComposeError, match='outside'):
        plan.map_path('/etc/passwd')


def test_order_prefixes_and_completed_dependencies(tmp_path):
    path = _write_compose(tmp_path, {
        'main': {'command': _py("print('main ran')"),
                 'depends_on': {'setup': {'condition': 'service_completed_successfully'}}},
        'setup': {'command': _py("import time; time.sleep(0.3); print('setup done')")},
    })
    code, out, _ = _launch('-f', path)
    assert code == 0, out
    lines = out.splitlines()
    assert 'setup-1  | setup done' in lines and 'main-1   | main ran' in lines, out
    assert lines.index('setup-1 exited with code 0') < lines.index('main-1   | main ran')


def test_a_failure_stops_everything_and_sets_the_status(tmp_path):
    path = _write_compose(tmp_path, {
        'stubborn': {'command': _py("""
            import signal, time
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            print('ready', flush=True)
            time.sleep(60)"""), 'stop_grace_period': '1s'},
        'polite': {'command': _py('import time; time.sleep(60)')},
        'bad': {'command': _py('import sys, time; time.sleep(0.5); sys.exit(3)'),
                'depends_on': ['stubborn', 'polite']},
    })
    code, out, elapsed = _launch('-f', path, '--exit-code-from', 'polite')
    assert code == 3, out
    assert 'bad-1 exited with code 3' in out
    assert 'polite-1 exited with code 130' in out  # SIGINT: Python's KeyboardInterrupt
    assert 'stubborn-1 did not stop in 1 s: SIGTERM' in out
    assert 'stubborn-1 exited with code 143' in out
    assert elapsed < 15


def test_exit_code_from_ends_the_graph_with_that_status(tmp_path):
    path = _write_compose(tmp_path, {
        'server': {'command': _py('import time; time.sleep(60)')},
        'client': {'command': _py("print('done')"), 'depends_on': ['server']},
    })
    code, out, elapsed = _launch('-f', path, '--exit-code-from', 'client')
    assert code == 0 and 'Stopping (client-1 exited)' in out, out
    assert 'server-1 exited with code' in out and elapsed < 15


def test_refuses_discovery_beyond_this_host(tmp_path):
    path = _write_compose(tmp_path, {'s': {'command': _py("print('started')"),
                                           'environment': {'X': '1'}}})
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')
    code, out, _ = _launch('-f', path, env=env)
    assert code == cl.EXIT_USAGE and 'refusing' in out and 'started' not in out, out
    code, out, _ = _launch('-f', path, '--allow-network-discovery', env=env)
    assert code == 0 and 's-1  | started' in out, out


# -- the launcher, on the compose graph -------------------------------------------------------
@pytest.fixture(scope='module')
def modules(tmp_path_factory):
    folder = tmp_path_factory.mktemp('modules')
    return {kind: str(random_module(folder, 'point_mass', kind, seed=i))
            for i, kind in enumerate(MODULE_VARIABLES)}


def _graph_env(modules, tmp_path, **extra):
    env = dict(os.environ, CAN_BAGS=str(tmp_path / 'bags'), CAN_MAX_EPISODES='1',
               CAN_EPISODE_STEPS='15', ROS_DOMAIN_ID=str(random.randint(1, 100)))
    # Random-weight modules stand in for the shipped ones (point_mass_base, ...).
    env.update({var: modules[kind] for kind, var in MODULE_VARIABLES.items()})
    env.update(extra)
    return env


@pytest.mark.ros
def test_a_finite_lockstep_run_ends_the_graph(modules, tmp_path):
    env = _graph_env(modules, tmp_path)
    code, out, _ = _launch('-f', COMPOSE, '--exit-code-from', 'sim', env=env, timeout=90)
    assert code == 0, out
    assert 'sim_node: steps=15 episodes=1 fallbacks=0 rejected=0' in out, out
    for name in ('sim', 'base', 'obstacle_0', 'recorder'):
        assert f'{name}-1 exited with code 0' in out, out
        assert any(line.startswith(f'{name}-1') and ' | ' in line
                   for line in out.splitlines()), name
    bags = list((tmp_path / 'bags').glob('rosbag2_*/metadata.yaml'))
    assert len(bags) == 1, out
    info = yaml.safe_load(bags[0].read_text())['rosbag2_bagfile_information']
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    # sim starts once the recorder subscribed to state/robot: no robot state is missing (15
    # steps, then the final state sim_node publishes after the last step).
    assert counts.get('/can/state/robot') == 16, counts
    assert {'/can/base/action', '/can/obstacle_0/action', '/can/reward'} <= set(counts)


@pytest.mark.ros
def test_a_failing_module_brings_the_graph_down(modules, tmp_path):
    env = _graph_env(modules, tmp_path, CAN_OBSTACLE_MODULE='no_such_module')
    code, out, _ = _launch('-f', COMPOSE, '--exit-code-from', 'sim', env=env, timeout=90)
    assert code == 2, out
    assert "attribute_node: parameter 'module'" in out, out
    assert 'obstacle_0-1 exited with code 2' in out and 'Stopping (obstacle_0-1 failed)' in out
    for name in ('sim', 'base', 'recorder'):
        assert f'{name}-1 exited with code' in out, out  # stopped and reaped


@pytest.mark.ros
def test_ctrl_c_stops_the_graph_cleanly(modules, tmp_path):
    env = _graph_env(modules, tmp_path, CAN_MAX_EPISODES='0')
    exe = rosproc.executable('can_bringup', 'compose_up')
    proc = subprocess.Popen([exe, '-f', str(COMPOSE)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env)
    bags = tmp_path / 'bags'
    assert rosproc.wait_until(lambda: any(bags.glob('rosbag2_*/*.mcap')), timeout=30)
    time.sleep(2.0)  # let the graph run a while: the interrupt comes mid-episode
    proc.send_signal(signal.SIGINT)
    code, out, _ = rosproc.finish(proc, timeout=30)
    assert code == 128 + signal.SIGINT, out
    for name in ('sim', 'base', 'obstacle_0', 'recorder'):
        assert f'{name}-1 exited with code 0' in out, out
    assert list(bags.glob('rosbag2_*/metadata.yaml')), 'the recorder did not close its bag'


def _avoiding_seed() -> int:
    """Return a seed whose first episode the shipped cascade, in process, ends without contact."""
    cascade = NumpyCascade([(load_numpy_module(str(MODELS / 'point_mass_base')), 'reach'),
                            (load_numpy_module(str(MODELS / 'point_mass_obstacle')),
                             'obstacle_0')])
    for seed in range(20):
        env = make_env('point_mass:reach+obstacle', 1)
        env.reset(seed=seed, random_level=1.0)
        contacts = 0
        while True:
            out = cascade.act({i: env.observe(i)[0] for i in env.instances})
            result = env.step(out.action[None])
            contacts += int(result.terms[0, 1] < 0)
            if result.terminated[0] or result.truncated[0]:
                break
        if result.success[0] and contacts == 0:
            return seed
    raise AssertionError('the shipped obstacle module avoids the obstacle in no seed of 20')


@pytest.mark.ros
def test_the_compose_graph_with_shipped_modules_reaches_the_target_and_avoids_the_obstacle(
        tmp_path):
    seed = _avoiding_seed()
    env = dict(os.environ, CAN_BAGS=str(tmp_path / 'bags'), CAN_MAX_EPISODES='1',
               CAN_SEED=str(seed), ROS_DOMAIN_ID=str(random.randint(1, 100)))
    code, out, _ = _launch('-f', COMPOSE, '--exit-code-from', 'sim', env=env, timeout=120)
    assert code == 0, out
    assert 'episodes=1 fallbacks=0 rejected=0' in out, out
    bag = next((tmp_path / 'bags').glob('rosbag2_*'))
    episode = read_episodes(bag)[0]
    assert episode['success'], episode
    assert episode['contact_steps'] == {'obstacle_0': 0}, episode


# -- the graph split across hosts: compose.hosts.yaml and deploy/hosts/*.env ------------------
HOSTS_FILE = ROOT / 'compose.hosts.yaml'
HOST_ENVS = sorted((ROOT / 'deploy' / 'hosts').glob('*.env'))


def test_the_hosts_variant_gives_every_service_of_the_graph_one_host(validator):
    default = set(_plans())
    environ = {'PATH': os.environ['PATH'], 'CAN_DISCOVERY_SERVER': '10.218.1.2:11811'}
    shares = {}
    for env_file in HOST_ENVS:
        project = cl.load_project([COMPOSE, HOSTS_FILE], env_file=env_file, environ=environ)
        assert not list(validator.iter_errors(project.model)), env_file.name
        names = cl.select_services(project, cl.active_profiles(project))
        shares[env_file.stem] = names
        for name in names:
            plan = cl.plan_service(project, name, environ)
            assert plan.env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET', name
            assert plan.env['ROS_DISCOVERY_SERVER'] == '10.218.1.2:11811', name
            assert set(plan.depends_on) <= set(names), f'{name} waits for another host'
        # No address is made up: without the server's (or an empty one) nothing starts.
        with pytest.raises(cl.ComposeError, match='set CAN_DISCOVERY_SERVER'):
            cl.load_project([COMPOSE, HOSTS_FILE], env_file=env_file,
                            environ={'PATH': os.environ['PATH']})
    assert sorted(shares) == ['modules', 'robot']
    every = [n for names in shares.values() for n in names]
    assert sorted(every) == sorted(default | {'discovery'}), shares  # each exactly once
    assert 'discovery' in shares['robot'] and 'sim' in shares['robot']


def test_reset_and_override_tags_merge_like_compose(tmp_path):
    base = _write_compose(tmp_path, {'a': {'command': 'true', 'depends_on': ['b', 'c'],
                                           'profiles': ['p']},
                                     'b': {'command': 'true'}, 'c': {'command': 'true'}})
    (tmp_path / 'over.yaml').write_text(
        'services:\n  a:\n    depends_on: !override [c]\n    profiles: !reset []\n')
    project = cl.load_project([base, tmp_path / 'over.yaml'], environ={})
    assert 'profiles' not in project.services['a']
    assert list(cl._as_dict(project.services['a']['depends_on'])) == ['c']
