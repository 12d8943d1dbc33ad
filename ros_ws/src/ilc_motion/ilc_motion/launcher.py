"""Start ROS 2 nodes as separate processes, the way ``ros2 run`` does.

When the ``ros2`` command is on PATH (a full Jazzy install) it is used as is:
``ros2 run <package> <executable> --ros-args ...``. Otherwise the executable is
resolved through the ament index exactly as ``ros2 run`` resolves it: the
package's prefix is the first entry of ``AMENT_PREFIX_PATH`` holding the marker
``share/ament_index/resource_index/packages/<package>``, and the executable is
``<prefix>/lib/<package>/<executable>``.

Every process gets localhost-only discovery and the caller's ``ROS_DOMAIN_ID``.
"""
from __future__ import annotations

import fcntl
import os
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Callable, Mapping, Sequence

import yaml

DOMAIN_ID_MIN = 1
DOMAIN_ID_MAX = 101  # Fast DDS refuses higher ids ("port number is too high").
_LOCK_DIR = Path(tempfile.gettempdir()) / 'ilc_motion_domains'


class LaunchError(RuntimeError):
    """A node could not be resolved, started or stopped."""


def package_prefix(package: str, ament_prefix_path: str | None = None) -> Path:
    """Return the install prefix of ``package`` from the ament index.

    Raises:
        LaunchError: the package is not in any prefix of AMENT_PREFIX_PATH.
    """
    search = ament_prefix_path if ament_prefix_path is not None else os.environ.get(
        'AMENT_PREFIX_PATH', '')
    for prefix in filter(None, search.split(os.pathsep)):
        marker = Path(prefix) / 'share' / 'ament_index' / 'resource_index' / 'packages' / package
        if marker.is_file():
            return Path(prefix)
    raise LaunchError(
        f"package '{package}' not found in the ament index (AMENT_PREFIX_PATH={search!r}); "
        'build the workspace (make build) and source ros_ws/install/setup.bash')


def executable_path(package: str, executable: str,
                    ament_prefix_path: str | None = None) -> Path:
    """Return ``<prefix>/lib/<package>/<executable>`` as ``ros2 run`` finds it."""
    path = package_prefix(package, ament_prefix_path) / 'lib' / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise LaunchError(f"no executable '{executable}' in package '{package}' ({path})")
    return path


def run_command(package: str, executable: str, ros_args: Sequence[str] = (),
                use_ros2_cli: bool | None = None) -> list[str]:
    """The argv that starts ``executable`` of ``package`` with ``--ros-args ros_args``.

    Args:
        use_ros2_cli: force (True) or forbid (False) ``ros2 run``; None uses it when
            the ``ros2`` command is on PATH.
    """
    ros2 = shutil.which('ros2')
    if use_ros2_cli is None:
        use_ros2_cli = ros2 is not None
    if use_ros2_cli:
        if ros2 is None:
            raise LaunchError('ros2 run requested, but the ros2 command is not on PATH')
        argv = [ros2, 'run', package, executable]
    else:
        argv = [str(executable_path(package, executable))]
    if ros_args:
        argv += ['--ros-args', *ros_args]
    return argv


class DomainLease:
    """Reserve a ROS_DOMAIN_ID on this machine with a lock file, so concurrent runs
    (tests, experiments) never share a domain. Release with :meth:`release` or as a
    context manager.
    """

    def __init__(self, domain_id: int | None = None) -> None:
        _LOCK_DIR.mkdir(parents=True, exist_ok=True)
        candidates = [domain_id] if domain_id is not None else self._candidates()
        for candidate in candidates:
            if not DOMAIN_ID_MIN <= candidate <= DOMAIN_ID_MAX:
                raise LaunchError(
                    f'ROS_DOMAIN_ID {candidate} out of range {DOMAIN_ID_MIN}..{DOMAIN_ID_MAX}')
            handle = open(_LOCK_DIR / f'{candidate}.lock', 'w')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.close()
                continue
            self.domain_id = candidate
            self._handle: IO[str] | None = handle
            return
        raise LaunchError(f'no free ROS_DOMAIN_ID among {candidates}')

    @staticmethod
    def _candidates() -> list[int]:
        span = DOMAIN_ID_MAX - DOMAIN_ID_MIN + 1
        start = os.getpid() % span
        return [DOMAIN_ID_MIN + (start + i) % span for i in range(span)]

    def release(self) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None

    def __enter__(self) -> 'DomainLease':
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def ros_environment(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for a node process: the caller's, with this domain and
    localhost-only discovery (discovery traffic never leaves the machine).
    """
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_STATIC_PEERS', None)
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    return env


def write_params_file(path: Path, node_name: str, parameters: Mapping[str, Any]) -> Path:
    """Write ``parameters`` as a ROS 2 parameter file for node ``node_name``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'w') as handle:
        yaml.safe_dump({node_name: {'ros__parameters': dict(parameters)}}, handle,
                       sort_keys=True)
    return path


@dataclass
class NodeSpec:
    """What to run: ``ros2 run package executable`` with a node name and parameters."""

    package: str
    executable: str
    name: str
    params_files: list[Path] = field(default_factory=list)
    parameters: dict[str, Any] = field(default_factory=dict)
    remappings: dict[str, str] = field(default_factory=dict)
    namespace: str = ''
    log_level: str = 'info'

    def ros_args(self, work_dir: Path) -> list[str]:
        args = ['-r', f'__node:={self.name}']
        if self.namespace:
            args += ['-r', f'__ns:={self.namespace}']
        for src, dst in self.remappings.items():
            args += ['-r', f'{src}:={dst}']
        for params_file in self.params_files:
            args += ['--params-file', str(params_file)]
        if self.parameters:
            overrides = write_params_file(work_dir / f'{self.name}.overrides.yaml',
                                          '/**', self.parameters)
            args += ['--params-file', str(overrides)]
        args += ['--log-level', self.log_level]
        return args


class NodeProcess:
    """One node in its own process, with its output in ``<log_dir>/<name>.log``."""

    def __init__(self, spec: NodeSpec, domain_id: int, log_dir: Path,
                 use_ros2_cli: bool | None = None) -> None:
        self.spec = spec
        self.domain_id = domain_id
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.log_path = self.log_dir / f'{spec.name}.log'
        self.argv = run_command(spec.package, spec.executable, spec.ros_args(self.log_dir),
                                use_ros2_cli)
        self.process: subprocess.Popen[bytes] | None = None

    def start(self) -> 'NodeProcess':
        log = open(self.log_path, 'ab')
        self.process = subprocess.Popen(
            self.argv, env=ros_environment(self.domain_id), stdout=log,
            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
        log.close()
        return self

    @property
    def pid(self) -> int:
        if self.process is None:
            raise LaunchError(f'{self.spec.name} was never started')
        return self.process.pid

    def poll(self) -> int | None:
        """Exit code, or None while running."""
        return None if self.process is None else self.process.poll()

    def is_running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def log_text(self) -> str:
        return self.log_path.read_text(errors='replace') if self.log_path.exists() else ''

    def wait(self, timeout_s: float) -> int:
        """Wait for the process to exit; raises subprocess.TimeoutExpired."""
        if self.process is None:
            raise LaunchError(f'{self.spec.name} was never started')
        return self.process.wait(timeout=timeout_s)

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """Stop cleanly: SIGINT (what Ctrl-C sends), then SIGTERM, then SIGKILL,
        each with ``timeout_s``. Returns the exit code.
        """
        if self.process is None:
            return None
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if self.process.poll() is not None:
                break
            try:
                os.killpg(self.process.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.process.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                continue
        return self.process.wait(timeout=timeout_s)

    def kill(self) -> None:
        """SIGKILL the node's whole process group (fault injection)."""
        if self.process is not None and self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait(timeout=5.0)


def wait_until(predicate: Callable[[], object], timeout_s: float, poll_s: float = 0.01,
               what: str = 'condition') -> None:
    """Poll ``predicate`` until true or raise TimeoutError after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f'timed out after {timeout_s:.1f} s waiting for {what}')
        time.sleep(poll_s)
