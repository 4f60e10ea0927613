"""
Hosts on one machine: network namespaces joined through a router namespace by veth pairs.

Each host is a network namespace with one interface, ``10.218.<k>.2/24``, on its own subnet,
whose other end sits in a router namespace (``10.218.<k>.1``) that forwards unicast between the
subnets. Linux does not route multicast without a multicast routing daemon, so DDS discovery by
multicast cannot cross from one host to another here: what works across hosts works without it,
as over a routed network or a VPN. The router has no other interface, so nothing leaves the
namespaces (the addresses are private and unreachable from anywhere else).

Each host runs its processes with ``ip netns exec`` in one process group (a ``sleep`` leads it),
so a host stops as a whole: SIGINT to the group, as Ctrl-C in its terminal would. Creating
namespaces needs root and a kernel that allows them; :func:`unavailable` says why not.
"""

import os
from pathlib import Path
import signal
import subprocess
import time
from typing import Mapping, Optional, Sequence

from can_bringup.graph import Graph, NodeSpec
import rosproc

SUBNET = '10.218'
"""First two octets of the hosts' addresses: host k is SUBNET.k.2, its router port SUBNET.k.1."""
DISCOVERY_PORT = 11811
"""UDP port of the Fast DDS discovery server (fastdds discovery's default)."""
DISCOVERY = ('server', 'peers')
"""Discovery modes: a Fast DDS discovery server, or ROS_STATIC_PEERS with SUBNET range."""


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(['ip', *args], capture_output=True, text=True, check=check)


def unavailable() -> Optional[str]:
    """Return why network namespaces cannot be made here, or None when they can."""
    if os.geteuid() != 0:
        return 'creating network namespaces needs root'
    probe = f'canprobe{os.getpid()}'
    try:
        made = _ip('netns', 'add', probe, check=False)
    except FileNotFoundError:
        return 'no `ip` command (iproute2) to create network namespaces'
    if made.returncode != 0:
        return f'the kernel does not allow network namespaces: {made.stderr.strip()}'
    _ip('netns', 'del', probe, check=False)
    return None


def _remove_stale() -> None:
    """Delete the namespaces a killed run left behind (``can<pid>...`` of a pid that is gone)."""
    listed = _ip('netns', 'list', check=False).stdout.split()
    for name in listed:
        pid = name[3:].split('h')[0].split('r')[0]
        if name.startswith('can') and pid.isdigit() and not Path(f'/proc/{pid}').exists():
            _ip('netns', 'del', name, check=False)


class Hosts:
    """
    Hosts as network namespaces; a context manager that removes them on exit.

    ``Hosts(['sim', 'modules'])``: ``address('sim')`` is that host's IPv4 address,
    ``start('sim', argv, log)`` runs a process there, ``stop('sim')`` stops that host.
    """

    def __init__(self, names: Sequence[str]) -> None:
        self.names = list(names)
        tag = f'can{os.getpid()}'
        self._router = f'{tag}r'
        self._netns = {name: f'{tag}h{k}' for k, name in enumerate(self.names)}
        self._leaders: dict[str, subprocess.Popen] = {}
        self._procs: dict[str, list[subprocess.Popen]] = {name: [] for name in self.names}

    def address(self, host: str) -> str:
        """Return ``host``'s address."""
        return f'{SUBNET}.{self.names.index(host) + 1}.2'

    def netns(self, host: str) -> str:
        """Return the name of ``host``'s network namespace (for ``ip netns exec``)."""
        return self._netns[host]

    def __enter__(self) -> 'Hosts':
        """Create the router, the hosts and their links."""
        _remove_stale()
        try:
            _ip('netns', 'add', self._router)
            _ip('-n', self._router, 'link', 'set', 'lo', 'up')
            for k, name in enumerate(self.names, 1):
                ns, host_if, router_if = self._netns[name], f'c{os.getpid()}h{k}', \
                    f'c{os.getpid()}r{k}'
                _ip('netns', 'add', ns)
                _ip('link', 'add', host_if, 'type', 'veth', 'peer', 'name', router_if)
                _ip('link', 'set', host_if, 'netns', ns)
                _ip('link', 'set', router_if, 'netns', self._router)
                _ip('-n', ns, 'addr', 'add', f'{SUBNET}.{k}.2/24', 'dev', host_if)
                _ip('-n', self._router, 'addr', 'add', f'{SUBNET}.{k}.1/24', 'dev', router_if)
                for where, dev in ((ns, 'lo'), (ns, host_if), (self._router, router_if)):
                    _ip('-n', where, 'link', 'set', dev, 'up')
                _ip('-n', ns, 'route', 'add', 'default', 'via', f'{SUBNET}.{k}.1')
            # Unicast forwarding between the subnets (a new namespace starts with it off).
            subprocess.run(['ip', 'netns', 'exec', self._router, 'sh', '-c',
                            'echo 1 > /proc/sys/net/ipv4/ip_forward'], check=True)
            for name in self.names:
                self._leaders[name] = subprocess.Popen(
                    ['ip', 'netns', 'exec', self._netns[name], 'sleep', '86400'],
                    process_group=0)
        except (subprocess.CalledProcessError, OSError) as exc:
            detail = getattr(exc, 'stderr', '') or str(exc)
            self.__exit__(None, None, None)
            raise RuntimeError(f'cannot create the hosts: {detail.strip()}') from None
        return self

    def start(self, host: str, argv: Sequence[str], log: Path,
              env: Optional[Mapping[str, str]] = None) -> subprocess.Popen:
        """Start ``argv`` on ``host`` in its process group, output to ``log``."""
        with open(log, 'w') as stream:
            proc = subprocess.Popen(
                ['ip', 'netns', 'exec', self._netns[host], *argv], stdout=stream,
                stderr=subprocess.STDOUT, text=True, env=None if env is None else dict(env),
                process_group=self._leaders[host].pid)
        proc.log_path = str(log)
        self._procs[host].append(proc)
        return proc

    def running_in_place(self) -> bool:
        """Return whether every running process of every host is in its host's namespace."""
        for host, procs in self._procs.items():
            want = os.stat(f'/run/netns/{self._netns[host]}').st_ino
            for proc in procs:
                try:
                    if proc.poll() is None and os.stat(f'/proc/{proc.pid}/ns/net').st_ino != want:
                        return False
                except FileNotFoundError:  # it has just exited
                    pass
        return True

    def stop(self, host: str, timeout: float = 15.0) -> None:
        """Stop every process of ``host``: SIGINT to its group, SIGKILL after ``timeout`` s."""
        leader = self._leaders.pop(host, None)
        if leader is None:
            return
        try:
            os.killpg(leader.pid, signal.SIGINT)
        except ProcessLookupError:
            pass
        deadline = time.monotonic() + timeout
        for proc in [*self._procs[host], leader]:
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()

    def __exit__(self, *exc_info) -> None:
        """Stop every host and delete the namespaces (their veth pairs go with them)."""
        for name in list(self._leaders):
            self.stop(name)
        for ns in [*self._netns.values(), self._router]:
            _ip('netns', 'del', ns, check=False)


def discovery_env(mode: str, hosts: Hosts, host: str, server_host: str = '') -> dict[str, str]:
    """
    Return the ROS environment of a node on ``host``.

    ``server``: every node is a client of the discovery server on ``server_host``
    (ROS_DISCOVERY_SERVER); ``peers``: every node lists the other hosts in ROS_STATIC_PEERS.
    Both with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (LOCALHOST would confine a node to its own
    host; inside these namespaces the subnet is the test's own).
    """
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_DISCOVERY_SERVER': '',
           'ROS_STATIC_PEERS': ''}
    if mode == 'server':
        env['ROS_DISCOVERY_SERVER'] = f'{hosts.address(server_host)}:{DISCOVERY_PORT}'
    elif mode == 'peers':
        env['ROS_STATIC_PEERS'] = ';'.join(hosts.address(h) for h in hosts.names if h != host)
    else:
        raise ValueError(f'unknown discovery mode {mode!r} (expected one of {DISCOVERY})')
    return env


def discovery_server_argv(hosts: Hosts, host: str) -> list[str]:
    """Return the command of the Fast DDS discovery server on ``host`` (server id 0)."""
    return ['fastdds', 'discovery', '--server-id', '0', '--udp-address', hosts.address(host),
            '--udp-port', str(DISCOVERY_PORT)]


class SplitGraph:
    """
    A cascade graph (:func:`can_bringup.graph.cascade`) with its nodes spread over hosts.

    ``layout`` maps each host to the names of the nodes it runs (``sim_node``, ``recorder``,
    ``base``, ``obstacle_0``, ...). With ``mode='server'`` the discovery server runs on the host
    of ``sim_node``. The recorder writes ``workdir/bag``.
    """

    def __init__(self, hosts: Hosts, layout: Mapping[str, Sequence[str]], mode: str,
                 graph: Graph, workdir: Path, domain_id: int = 7) -> None:
        self.hosts, self.layout, self.mode, self.workdir = hosts, dict(layout), mode, workdir
        self.where = {item: host for host, items in layout.items() for item in items}
        missing = {node.name for node in graph.nodes} - set(self.where)
        if missing:
            raise ValueError(f'the layout places no host for {sorted(missing)}')
        self.server_host = self.where['sim_node']
        self.domain_id = domain_id
        self.bag = workdir / 'bag'
        self.graph = graph.replace(graph['recorder'].with_parameters(
            output=str(self.bag), discovery_interval=0.1))
        self.sim: Optional[subprocess.Popen] = None
        self.recorder: Optional[subprocess.Popen] = None

    def env(self, host: str) -> dict[str, str]:
        """Return the environment of a node on ``host``."""
        return {**os.environ, 'ROS_DOMAIN_ID': str(self.domain_id),
                **discovery_env(self.mode, self.hosts, host, self.server_host)}

    def _start(self, node: NodeSpec, extra_env: Optional[Mapping[str, str]] = None):
        host = self.where[node.name]
        argv = [rosproc.executable(node.package, node.executable), '--ros-args',
                *node.ros_args(self.graph.namespace)]
        return self.hosts.start(host, argv, self.workdir / f'{node.name}.log',
                                {**self.env(host), **(extra_env or {})})

    def start_cascade(self, timeout: float = 90.0) -> None:
        """
        Start the discovery server, the recorder and the modules; wait until they see each other.

        The wait ends once the recorder has discovered every stage's action topic (it logs
        ``recording TOPIC``), which it can only do through discovery across the hosts.
        """
        if self.mode == 'server':
            self.hosts.start(self.server_host, discovery_server_argv(self.hosts, self.server_host),
                             self.workdir / 'discovery_server.log', self.env(self.server_host))
        # A discovery server tells a client only of the endpoints that match its own; the
        # recorder lists the whole graph to find its topics, so it is a super client (as
        # `ros2 topic list` must be).
        self.recorder = self._start(self.graph['recorder'], {'ROS_SUPER_CLIENT': 'TRUE'})
        for node in self.graph.modules:
            self._start(node)
        topics = [self.graph.action_topic(inst) for inst in self.graph.instances]
        log = Path(self.recorder.log_path)
        deadline = time.monotonic() + timeout
        while not all(f'recording {t} ' in log.read_text() for t in topics):
            if time.monotonic() > deadline or self.recorder.poll() is not None:
                raise RuntimeError(f'the recorder did not discover every stage in {timeout:g} s'
                                   f' ({self.mode}):\n{log.read_text()[-2000:]}')
            time.sleep(0.2)

    def start_sim(self) -> subprocess.Popen:
        """Start sim_node; it waits for the modules and the recorder to subscribe."""
        self.sim = self._start(self.graph['sim_node'])
        return self.sim

    def stop(self) -> None:
        """Stop the hosts: sim's first, the recorder's last (it closes the bag)."""
        order = sorted(self.layout, key=lambda h: ('sim_node' not in self.layout[h],
                                                   'recorder' in self.layout[h]))
        for host in order:
            self.hosts.stop(host)
