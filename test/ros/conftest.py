"""Harness for process-level ROS 2 tests: isolation, the colcon install, starting executables.

What it gives a test (fixtures are injected by name; the helpers are also reachable through
the ``ros_harness`` fixture, which works whatever pytest's import mode):

``ros_domain`` (function, autouse)
    A ``ROS_DOMAIN_ID`` in 1..100 reserved for this test (an ``flock`` under the temp dir
    keeps parallel runs on the machine apart) and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``,
    both set in ``os.environ`` for the test process and inherited by the processes it
    starts. Returns the id.
``colcon_install`` (session)
    Runs the colcon step of ``scripts/setup_env.sh`` (``--colcon-only``: skipped when the
    sources are unchanged) and returns ``<repo>/install``; fails the tests with the build
    log when it cannot be built.
``rclpy_context``
    An initialized ``rclpy.Context`` of the test's own (shut down afterwards), for nodes in
    the test process: ``rclpy.create_node("probe", context=rclpy_context)``.
``ros_process``
    Factory ``ros_process(pkg, exe, params=None, args=())`` starting the executable that
    ``ros2 run pkg exe`` would start (via :func:`resolve_executable`), with
    ``--ros-args -p name:=value`` for ``params``; returns a :class:`RosProcess`. Every
    process still running at teardown is stopped with SIGINT (killed after a timeout).

``ros_harness``
    A namespace with the helpers below: ``resolve_executable``, ``ros_run_env``,
    ``ament_prefix_path``, ``ros_args``, ``RosProcess``, ``spin_until``.

Helpers: :func:`resolve_executable`, :func:`ros_run_env`, :class:`RosProcess`,
:func:`spin_until`.

Example::

    def test_node(ros_process, rclpy_context, ros_harness):
        arm = ros_process("manip_planner", "sim_arm", params={"publish_rate": 50.0})
        arm.wait_for_line("sim_arm ready")
        node = rclpy.create_node("probe", context=rclpy_context)
        ...
        assert arm.stop() == 0       # SIGINT: clean exit
"""

from __future__ import annotations

import contextlib
import fcntl
import itertools
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Callable, Dict, Iterable, List, Optional

import pytest

REPO = Path(__file__).resolve().parents[2]
VENV = Path(sys.prefix)
INSTALL = REPO / "install"
_COUNTER = itertools.count()


# ---------------------------------------------------------------------- lookup as ros2 run does
def ament_prefix_path() -> str:
    """``AMENT_PREFIX_PATH`` of a sourced workspace: ``<repo>/install/manip_planner:<venv>``."""
    return f"{INSTALL / 'manip_planner'}{os.pathsep}{VENV}"


def ros_run_env(base: Optional[Dict[str, str]] = None) -> Dict[str, str]:
    """Environment of a process started like ``ros2 run`` after sourcing ``install/setup.bash``.

    ``AMENT_PREFIX_PATH`` as :func:`ament_prefix_path`, the install's site-packages first on
    ``PYTHONPATH`` (so the installed copy of the package runs), the venv's ``bin`` on
    ``PATH``, unbuffered Python and uncolored, unbuffered ROS logging (so output can be
    matched line by line). ``ROS_DOMAIN_ID`` and the discovery range come from ``base``
    (default ``os.environ``, where the ``ros_domain`` fixture put them).
    """
    env = dict(os.environ if base is None else base)
    env["AMENT_PREFIX_PATH"] = ament_prefix_path()
    site = (
        INSTALL / "manip_planner" / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    )
    env["PYTHONPATH"] = os.pathsep.join([str(site)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    env["PATH"] = os.pathsep.join([str(VENV / "bin"), env.get("PATH", "")])
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    env["RCUTILS_LOGGING_BUFFERED_STREAM"] = "0"
    return env


def resolve_executable(pkg: str, exe: str) -> Path:
    """``<prefix>/lib/<pkg>/<exe>``: the file ``ros2 run <pkg> <exe>`` executes.

    The package prefix is looked up in the ament index exactly as ``ros2 run`` does
    (``ament_index_python.packages.get_package_prefix``) with ``AMENT_PREFIX_PATH`` of
    :func:`ament_prefix_path`.

    Raises
    ------
    FileNotFoundError
        When the package is not in the index or has no such executable.
    """
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    saved = os.environ.get("AMENT_PREFIX_PATH")
    os.environ["AMENT_PREFIX_PATH"] = ament_prefix_path()
    try:
        prefix = Path(get_package_prefix(pkg))
    except PackageNotFoundError:
        raise FileNotFoundError(f"package {pkg!r} not found in AMENT_PREFIX_PATH={ament_prefix_path()}") from None
    finally:
        if saved is None:
            os.environ.pop("AMENT_PREFIX_PATH", None)
        else:
            os.environ["AMENT_PREFIX_PATH"] = saved
    path = prefix / "lib" / pkg / exe
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise FileNotFoundError(f"no executable {exe!r} in {prefix / 'lib' / pkg}")
    return path


def ros_args(params: Optional[Dict[str, object]] = None, remaps: Optional[Dict[str, str]] = None) -> List[str]:
    """``--ros-args -p name:=value ... -r from:=to`` for parameters (YAML-formatted) and remaps."""
    out: List[str] = []
    for name, value in (params or {}).items():
        out += ["-p", f"{name}:={_yaml_value(value)}"]
    for src, dst in (remaps or {}).items():
        out += ["-r", f"{src}:={dst}"]
    return ["--ros-args"] + out if out else []


def _yaml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_yaml_value(v) for v in value) + "]"
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    return str(value)


class RosProcess:
    """A started executable whose combined stdout/stderr is collected line by line.

    Parameters
    ----------
    cmd : list of str
        Command line.
    env : dict
        Environment (see :func:`ros_run_env`).
    name : str
        Label for error messages.
    """

    def __init__(self, cmd: List[str], env: Dict[str, str], name: str = "process"):
        self.name = name
        self.cmd = list(cmd)
        self._lines: List[str] = []
        self._cond = threading.Condition()
        self.proc = subprocess.Popen(
            self.cmd,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            bufsize=1,
            start_new_session=True,
        )
        self._reader = threading.Thread(target=self._read, name=f"{name}-output", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self._cond:
                self._lines.append(line.rstrip("\n"))
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    @property
    def pid(self) -> int:
        return self.proc.pid

    @property
    def output(self) -> str:
        """Everything printed so far (stdout and stderr)."""
        with self._cond:
            return "\n".join(self._lines)

    def lines(self) -> List[str]:
        """Output lines so far."""
        with self._cond:
            return list(self._lines)

    def running(self) -> bool:
        return self.proc.poll() is None

    def wait_for_line(self, pattern: str, timeout: float = 10.0, start: int = 0) -> str:
        """First output line from index ``start`` matching the regex ``pattern``.

        Raises
        ------
        AssertionError
            With the collected output, on timeout or when the process exits first.
        """
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for line in self._lines[start:]:
                    if regex.search(line):
                        return line
                remaining = deadline - time.monotonic()
                if remaining <= 0 or (self.proc.poll() is not None and not self._reader.is_alive()):
                    break
                self._cond.wait(min(remaining, 0.1))
        raise AssertionError(
            f"{self.name}: no line matching {pattern!r} within {timeout} s "
            f"(exit code {self.proc.poll()}); output:\n{self.output}"
        )

    def stop(self, timeout: float = 5.0) -> int:
        """SIGINT, wait up to ``timeout`` s, then SIGKILL; returns the exit code."""
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=5.0)
        self._reader.join(timeout=2.0)
        return self.proc.returncode

    def wait(self, timeout: float = 10.0) -> int:
        """Wait for the process to exit by itself; returns the exit code."""
        self.proc.wait(timeout=timeout)
        self._reader.join(timeout=2.0)
        return self.proc.returncode


def spin_until(executor, predicate: Callable[[], bool], timeout: float = 5.0, step: float = 0.02) -> bool:
    """Spin ``executor`` until ``predicate()`` is true or ``timeout`` s pass; returns the predicate."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=step)
    return bool(predicate())


# ---------------------------------------------------------------------- fixtures
@pytest.fixture(autouse=True)
def ros_domain(monkeypatch) -> Iterable[int]:
    """A ROS_DOMAIN_ID (1..100) reserved for this test, and localhost-only discovery."""
    lock_dir = Path(tempfile.gettempdir())
    start = (os.getpid() * 7 + next(_COUNTER)) % 100
    handle = None
    domain = None
    for k in range(100):
        candidate = 1 + (start + k) % 100
        fh = open(lock_dir / f"manip_planner_ros_domain_{candidate}.lock", "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        handle, domain = fh, candidate
        break
    if handle is None:
        pytest.fail("no free ROS_DOMAIN_ID in 1..100 (all locked by other test runs)")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    monkeypatch.delenv("ROS_STATIC_PEERS", raising=False)
    try:
        yield domain
    finally:
        fcntl.flock(handle, fcntl.LOCK_UN)
        handle.close()


@pytest.fixture(scope="session")
def colcon_install() -> Path:
    """``<repo>/install`` built by ``scripts/setup_env.sh --colcon-only`` (serialized by a lock)."""
    (REPO / "build").mkdir(exist_ok=True)
    env = dict(os.environ, MANIP_PLANNER_VENV=str(VENV))
    with open(REPO / "build" / ".colcon.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        result = subprocess.run(
            ["bash", str(REPO / "scripts" / "setup_env.sh"), "--colcon-only"],
            env=env,
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=300,
        )
    if result.returncode != 0:
        pytest.fail(
            "the colcon install of manip_planner could not be built (bash scripts/setup_env.sh "
            f"--colcon-only, exit {result.returncode}):\n{result.stdout}\n{result.stderr}",
            pytrace=False,
        )
    marker = INSTALL / "manip_planner" / "share" / "ament_index" / "resource_index" / "packages" / "manip_planner"
    if not marker.is_file():
        pytest.fail(
            f"colcon ran but the ament index marker {marker} is missing; run bash scripts/setup_env.sh", pytrace=False
        )
    return INSTALL


@pytest.fixture
def rclpy_context(ros_domain):
    """An initialized rclpy context of the test's own (domain from ``ros_domain``)."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@pytest.fixture
def ros_harness():
    """The harness helpers as one namespace (import-mode independent)."""
    import types

    return types.SimpleNamespace(
        resolve_executable=resolve_executable,
        ros_run_env=ros_run_env,
        ament_prefix_path=ament_prefix_path,
        ros_args=ros_args,
        RosProcess=RosProcess,
        spin_until=spin_until,
        REPO=REPO,
        VENV=VENV,
        INSTALL=INSTALL,
    )


@pytest.fixture
def ros_process(colcon_install, ros_domain):
    """Factory starting executables as ``ros2 run`` would; stops them all at teardown."""
    started: List[RosProcess] = []

    def start(
        pkg: str,
        exe: str,
        params: Optional[Dict[str, object]] = None,
        args: Iterable[str] = (),
        remaps: Optional[Dict[str, str]] = None,
    ) -> RosProcess:
        path = resolve_executable(pkg, exe)
        cmd = [str(path)] + list(args) + ros_args(params, remaps)
        proc = RosProcess(cmd, ros_run_env(), name=f"{pkg}/{exe}")
        started.append(proc)
        return proc

    yield start
    for proc in started:
        proc.stop()
