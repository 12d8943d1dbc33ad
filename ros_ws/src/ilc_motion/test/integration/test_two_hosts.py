"""Two hosts: slider_sim on one, the controller, learner, reference server and
the probe on the other, as two network namespaces joined by a veth pair.

Discovery stays inside the namespaces by construction: each namespace has only
``lo`` and its end of the veth pair (10.213.x.y/30), no route out, so no packet can
reach the machine's real interface. Inside them every process uses
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` plus ``ROS_STATIC_PEERS=<the other
end's address>`` (unicast discovery to exactly one peer; no multicast at all).
The namespaces are removed when the test ends, even on failure. Creating
them needs root (CAP_SYS_ADMIN + CAP_NET_ADMIN): where ``ip netns add`` is refused
(a non-root user, a container without those capabilities) or ``ip`` is missing, the
test SKIPS with ip's own reason; once the namespaces exist, any later set-up
error is a failure.

A 2 s trial on two hosts must give the same trial data (to 1e-12) as the same
trial on one host.
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest

pytest.importorskip('rclpy')

from ilc_motion.launcher import NodeProcess, NodeSpec, ros_environment  # noqa: E402

HERE = Path(__file__).resolve().parent
PROBE = HERE / 'two_hosts_probe.py'
N = 2000                      # 2 s trial at 1 kHz
TRIAL_TIMEOUT_S = 90.0
NODE_PARAMS = {
    'trajectory_server': {'duration_s': N * 1e-3},
    'slider_sim': {'disturbance_start_s': 1.0, 'noise_std_m': 1e-6, 'noise_seed': 11},
    'pd_controller': {},
    'ilc_learner': {},
}
PACKAGES = {'trajectory_server': 'trajectory_server', 'slider_sim': 'slider_sim',
            'pd_controller': 'ilc_controller', 'ilc_learner': 'ilc_controller'}


def ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    exe = shutil.which('ip') or '/usr/sbin/ip'
    return subprocess.run([exe, *args], capture_output=True, text=True, check=check, timeout=30)


class Netns:
    """A namespace ``name`` whose only links are lo and one veth end ``dev``."""

    def __init__(self, name: str, dev: str, address: str) -> None:
        self.name, self.dev, self.address = name, dev, address

    def run(self, *args: str) -> str:
        return ip('netns', 'exec', self.name, *args).stdout

    def counters(self) -> tuple[int, int]:
        """(rx_packets, tx_packets) of the veth end."""
        base = Path('/sys/class/net') / self.dev / 'statistics'
        out = self.run('cat', str(base / 'rx_packets'), str(base / 'tx_packets')).split()
        return int(out[0]), int(out[1])


@contextlib.contextmanager
def two_hosts() -> Iterator[tuple[Netns, Netns]]:
    """Create the two namespaces and the veth pair; remove them on exit, whatever
    happened. A refused ``ip netns add`` skips the test with the reason (see the
    module docstring).
    """
    pid = os.getpid()
    a = Netns(f'ilc_a_{pid}', f'ilca{pid % 10**7}', f'10.213.{pid % 64}.1')
    b = Netns(f'ilc_b_{pid}', f'ilcb{pid % 10**7}', f'10.213.{pid % 64}.2')
    created: list[str] = []
    try:
        for ns in (a, b):
            try:
                result = ip('netns', 'add', ns.name, check=False)
            except FileNotFoundError:
                pytest.skip("network namespaces cannot be made here: no 'ip' command "
                            '(iproute2)')
            if result.returncode != 0:
                pytest.skip(f"network namespaces cannot be made here: 'ip netns add' failed "
                            f'({result.stderr.strip() or result.returncode}); this test needs '
                            'root (CAP_SYS_ADMIN and CAP_NET_ADMIN), as in CI')
            created.append(ns.name)
        try:
            ip('link', 'add', a.dev, 'type', 'veth', 'peer', 'name', b.dev)
            for ns in (a, b):
                ip('link', 'set', ns.dev, 'netns', ns.name)
                ip('-n', ns.name, 'addr', 'add', f'{ns.address}/30', 'dev', ns.dev)
                ip('-n', ns.name, 'link', 'set', 'lo', 'up')
                ip('-n', ns.name, 'link', 'set', ns.dev, 'up')
        except subprocess.CalledProcessError as exc:
            pytest.fail(f'setting up the namespaces failed: {" ".join(exc.cmd)}: '
                        f'{exc.stderr.strip()}', pytrace=False)
        yield a, b
    finally:
        for name in created:
            ip('netns', 'del', name, check=False)   # also destroys the veth pair
        if Path('/sys/class/net', a.dev).exists():   # not moved into its namespace
            ip('link', 'del', a.dev, check=False)
        leftover = [name for name in created if name in ip('netns', 'list').stdout]
        assert not leftover, f'network namespaces not removed: {leftover}'


class NetnsNodeProcess(NodeProcess):
    """A node started with ``ip netns exec <ns>`` and the given discovery settings."""

    def __init__(self, spec: NodeSpec, domain_id: int, log_dir: Path, netns: Netns | None,
                 peer: str | None) -> None:
        super().__init__(spec, domain_id, log_dir)
        self.env = discovery_env(domain_id, peer)
        if netns is not None:
            self.argv = [shutil.which('ip') or '/usr/sbin/ip', 'netns', 'exec', netns.name,
                         *self.argv]

    def start(self) -> 'NetnsNodeProcess':
        with open(self.log_path, 'ab') as log:
            self.process = subprocess.Popen(self.argv, env=self.env, stdout=log,
                                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                            start_new_session=True)
        return self


def discovery_env(domain_id: int, peer: str | None) -> dict[str, str]:
    env = ros_environment(domain_id)          # LOCALHOST, this domain
    if peer is not None:
        env['ROS_STATIC_PEERS'] = peer
    return env


def run_trial(domain_id: int, work: Path, sim_ns: Netns | None, ctl_ns: Netns | None
              ) -> dict:
    """Start the four nodes (slider_sim in ``sim_ns``, the others and the probe in
    ``ctl_ns``; None = root namespace) and return the probe's JSON.
    """
    work.mkdir(parents=True, exist_ok=True)
    procs: list[NodeProcess] = []
    sim_peer = ctl_ns.address if ctl_ns is not None else None
    ctl_peer = sim_ns.address if sim_ns is not None else None
    out = work / 'trial.json'
    try:
        for name, params in NODE_PARAMS.items():
            on_sim_host = name == 'slider_sim'
            spec = NodeSpec(PACKAGES[name], name, name, parameters=params)
            procs.append(NetnsNodeProcess(spec, domain_id, work,
                                          sim_ns if on_sim_host else ctl_ns,
                                          sim_peer if on_sim_host else ctl_peer).start())
        argv = [sys.executable, str(PROBE), str(out), '--timeout', str(TRIAL_TIMEOUT_S)]
        if ctl_ns is not None:
            argv = [shutil.which('ip') or '/usr/sbin/ip', 'netns', 'exec', ctl_ns.name, *argv]
        result = subprocess.run(argv, env=discovery_env(domain_id, ctl_peer),
                                capture_output=True, text=True, timeout=TRIAL_TIMEOUT_S + 30)
        logs = '\n'.join(f'--- {p.spec.name}\n{p.log_text()[-2000:]}' for p in procs)
        assert result.returncode == 0, f'probe failed:\n{result.stderr}\n{logs}'
        assert all(p.is_running() for p in procs), logs
        return json.loads(out.read_text())
    finally:
        for proc in reversed(procs):
            proc.stop(timeout_s=5.0)


def test_two_hosts_give_the_same_trial_as_one_host(domain_id: int, tmp_path: Path) -> None:
    with two_hosts() as (sim_host, ctl_host):
        check_two_hosts(domain_id, tmp_path, sim_host, ctl_host)


def check_two_hosts(domain_id: int, tmp_path: Path, sim_host: Netns, ctl_host: Netns) -> None:
    # Confinement by construction: lo and one veth end per namespace, no route out.
    for ns in (sim_host, ctl_host):
        links = sorted(re.findall(r'^\d+: ([^:@]+)', ns.run('ip', '-o', 'link', 'show'),
                                  re.MULTILINE))
        assert links == sorted(['lo', ns.dev]), links
        routes = ns.run('ip', 'route', 'show').strip().splitlines()
        assert routes and all(not r.startswith('default') for r in routes), routes
        assert all('10.213.' in r for r in routes), routes

    one = run_trial(domain_id, tmp_path / 'one_host', None, None)
    before = sim_host.counters()
    two = run_trial(domain_id, tmp_path / 'two_hosts', sim_host, ctl_host)
    after = sim_host.counters()

    # The lockstep traffic really crossed the link: >= one state and one command
    # per sample (plus discovery and the once-per-trial messages).
    rx, tx = after[0] - before[0], after[1] - before[1]
    assert rx >= N and tx >= N, f'veth carried only {rx} rx / {tx} tx packets'
    assert two['health'] == one['health'] and two['health']['valid'] \
        and two['health']['lost'] == 0, two['health']
    for name, values in one['signals'].items():
        np.testing.assert_allclose(two['signals'][name], values, rtol=0, atol=1e-12,
                                   err_msg=name)
    np.testing.assert_allclose(two['delta_u_1'], one['delta_u_1'], rtol=0, atol=1e-12)
    assert np.max(np.abs(one['signals']['e'])) > 1e-4
    print(f'one host {one["wall_s"]:.2f} s, two hosts {two["wall_s"]:.2f} s for {N} samples; '
          f'veth {rx} rx / {tx} tx packets on the plant side')
