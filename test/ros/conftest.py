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
import types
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


# ---------------------------------------------------------------------- planner set-ups
#: The UR10's joints, in the planner's order.
JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
#: The planner's default (relative) trajectory topic, resolved in the root namespace.
TRAJECTORY_TOPIC = "/joint_trajectory_controller/joint_trajectory"


def _lock_domain(start: int):
    """``(domain, lock file)``: the first free ROS_DOMAIN_ID from ``start`` (the ``ros_domain`` lock files)."""
    lock_dir = Path(tempfile.gettempdir())
    for k in range(100):
        candidate = 1 + (start + k) % 100
        fh = open(lock_dir / f"manip_planner_ros_domain_{candidate}.lock", "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return candidate, fh
        except OSError:
            fh.close()
    pytest.fail("no free ROS_DOMAIN_ID in 1..100 (all locked by other test runs)")


def reserve_domain():
    """``(domain, lock file)`` reserved for a whole set-up (a module fixture); unlock with :func:`release_domain`."""
    return _lock_domain(os.getpid() * 13 + 50 + next(_COUNTER))


def release_domain(lock) -> None:
    fcntl.flock(lock, fcntl.LOCK_UN)
    lock.close()


def start_executable(
    exe: str,
    domain: int,
    params: Optional[Dict[str, object]] = None,
    remaps: Optional[Dict[str, str]] = None,
    env: Optional[Dict[str, str]] = None,
) -> RosProcess:
    """Start ``ros2 run manip_planner <exe>`` on ``domain`` (localhost discovery) with ``params``."""
    base = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", **(env or {}))
    cmd = [str(resolve_executable("manip_planner", exe))] + ros_args(params, remaps)
    return RosProcess(cmd, ros_run_env(base), name=exe)


class Answer:
    """A service response plus ``elapsed``: the call's wall time, s."""

    def __init__(self, response, elapsed):
        self.response = response
        self.elapsed = elapsed

    def __getattr__(self, name):
        return getattr(self.response, name)


class PlannerProbe:
    """The test's node on a set-up's domain: goals (point, pose), obstacles, service, action and
    parameter calls; records diagnostics, trajectories, markers and joint states.

    Parameters
    ----------
    domain : int
    ns : str
        Namespace of the planner and the arm ("" = root).
    node : str
        The planner node's name.
    default_start : sequence of float, optional
        Start of :meth:`call` when none is given (None: plan from the node's joint states).
    spin_step, spin_timeout : float
        Defaults of :meth:`spin_until`, s.
    """

    def __init__(self, domain, ns="", node="planner_node", default_start=None, spin_step=0.02, spin_timeout=10.0):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PointStamped, PoseStamped
        from rcl_interfaces.srv import SetParameters
        from rclpy.action import ActionClient
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory
        from visualization_msgs.msg import MarkerArray

        from manip_planner.msg_adapters.diagnostics import diagnostics_to_dicts
        from manip_planner_msgs.action import PlanTrajectory as PlanAction
        from manip_planner_msgs.msg import ObstacleArray
        from manip_planner_msgs.srv import PlanTrajectory

        self.ns = ns
        self.default_start = default_start
        self.spin_step, self.spin_timeout = spin_step, spin_timeout
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("probe", context=self.context)
        self.diagnostics, self.trajectories, self.markers, self.states = [], [], [], []
        self.node.create_subscription(
            DiagnosticArray, "/diagnostics", lambda m: self.diagnostics.extend(diagnostics_to_dicts(m)), 100
        )
        self.node.create_subscription(JointTrajectory, ns + TRAJECTORY_TOPIC, self.trajectories.append, 10)
        self.node.create_subscription(MarkerArray, f"{ns}/{node}/markers", self.markers.append, 10)
        self.node.create_subscription(JointState, ns + "/joint_states", self.states.append, qos_profile_sensor_data)
        self.goal_pub = self.point_pub = self.node.create_publisher(PointStamped, ns + "/goal_point", 100)
        self.pose_pub = self.node.create_publisher(PoseStamped, ns + "/goal_pose", 10)
        self.obstacle_pub = self.node.create_publisher(ObstacleArray, ns + "/obstacles", 10)
        self.js_pub = self.node.create_publisher(JointState, ns + "/joint_states", 10)
        self.client = self.node.create_client(PlanTrajectory, f"{ns}/{node}/plan")
        self.param_client = self.node.create_client(SetParameters, f"{ns}/{node}/set_parameters")
        self.action = ActionClient(self.node, PlanAction, f"{ns}/{node}/plan_trajectory")
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate, timeout=None) -> bool:
        return spin_until(self.executor, predicate, self.spin_timeout if timeout is None else timeout, self.spin_step)

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def request(self, goal=None, frame="base_link", start="default", names=JOINTS, **fields):
        """A ``~/plan`` request (duration 2 s unless given: 0 would ask for the shortest)."""
        from manip_planner.scenarios import UNCONSTRAINED
        from manip_planner_msgs.srv import PlanTrajectory

        goal = UNCONSTRAINED.goal_position if goal is None else goal
        start = self.default_start if isinstance(start, str) and start == "default" else start
        fields.setdefault("duration", 2.0)
        req = PlanTrajectory.Request()
        req.goal.header.frame_id = frame
        req.goal.point.x, req.goal.point.y, req.goal.point.z = (float(v) for v in goal)
        if start is not None:
            req.start.name = list(names)
            req.start.position = [float(v) for v in start]
        for key, value in fields.items():
            setattr(req, key, value)
        return req

    def call(self, goal=None, frame="base_link", start="default", names=JOINTS, timeout=30.0, **fields) -> Answer:
        req = self.request(goal, frame, start, names, **fields)
        t0 = time.monotonic()
        future = self.client.call_async(req)
        assert self.spin_until(future.done, timeout), "no service response"
        return Answer(future.result(), time.monotonic() - t0)

    def set_params(self, **values):
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        req = SetParameters.Request()
        req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        future = self.param_client.call_async(req)
        assert self.spin_until(future.done, 10.0), "no set_parameters response"
        return future.result().results

    def publish_goal(self, goal, frame="base_link"):
        from geometry_msgs.msg import PointStamped

        msg = PointStamped()
        msg.header.frame_id = frame
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.point.x, msg.point.y, msg.point.z = (float(v) for v in goal)
        self.goal_pub.publish(msg)

    def topic_record(self, goal, since=0):
        """The diagnostics record of a topic goal (matched by its coordinates)."""
        wanted = tuple(float(v) for v in goal)
        for d in self.diagnostics[since:]:
            if d.get("source") == "topic" and (d.get("goal_x"), d.get("goal_y"), d.get("goal_z")) == wanted:
                return d
        return None

    def position(self):
        import numpy as np

        msg = self.states[-1]
        index = {n: i for i, n in enumerate(msg.name)}
        return np.array([msg.position[index[n]] for n in JOINTS])

    def wait_at_rest(self, timeout=15.0):
        """Until two joint states 0.2 s apart agree (the arm finished its trajectory)."""
        import numpy as np

        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.spin_for(0.2)
            a = self.position()
            self.spin_for(0.2)
            if np.max(np.abs(self.position() - a)) < 1e-6:
                return self.position()
        pytest.fail("the arm did not come to rest")

    def close(self):
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@contextlib.contextmanager
def planner_system(
    planner_params: Dict[str, object],
    arm_params: Optional[Dict[str, object]] = None,
    env: Optional[Dict[str, str]] = None,
    ready: Callable[[PlannerProbe], bool] = lambda probe: True,
    wait_for_joint_states: bool = True,
    **probe_kwargs,
):
    """A planner_node (and, with ``arm_params``, a sim_arm) on a domain of their own, and a probe.

    Waits until the node is ready, its service answers, the probe hears the arm and
    ``ready(probe)`` holds; with an arm and ``wait_for_joint_states``, until the node itself
    has the arm's joint states. Yields a namespace ``probe, planner, arm, domain, h``; stops
    everything afterwards.
    """
    domain, lock = reserve_domain()
    arm = start_executable("sim_arm", domain, arm_params) if arm_params is not None else None
    planner = start_executable("planner_node", domain, planner_params, env=env)
    probe = PlannerProbe(domain, **probe_kwargs)
    try:
        planner.wait_for_line("planner_node.*ready", timeout=60.0)
        assert probe.spin_until(
            lambda: probe.client.service_is_ready() and (arm is None or len(probe.states) > 2) and ready(probe),
            30.0,
        ), planner.output
        if arm is not None and wait_for_joint_states:
            # an unreachable goal is rejected right after the joint state is read: no plan is made
            deadline = time.monotonic() + 20.0
            while probe.call(goal=(3.0, 0.0, 0.0), start=None).error_code == "no_joint_state":
                assert time.monotonic() < deadline, planner.output
                probe.spin_for(0.1)
        yield types.SimpleNamespace(probe=probe, planner=planner, arm=arm, domain=domain, h=_namespace())
    finally:
        probe.close()
        planner.stop()
        if arm is not None:
            arm.stop()
        release_domain(lock)


def _namespace() -> types.SimpleNamespace:
    return types.SimpleNamespace(
        resolve_executable=resolve_executable,
        ros_run_env=ros_run_env,
        ament_prefix_path=ament_prefix_path,
        ros_args=ros_args,
        RosProcess=RosProcess,
        spin_until=spin_until,
        reserve_domain=reserve_domain,
        release_domain=release_domain,
        start_executable=start_executable,
        PlannerProbe=PlannerProbe,
        planner_system=planner_system,
        JOINTS=JOINTS,
        REPO=REPO,
        VENV=VENV,
        INSTALL=INSTALL,
    )


# ---------------------------------------------------------------------- fixtures
@pytest.fixture(autouse=True)
def ros_domain(monkeypatch) -> Iterable[int]:
    """A ROS_DOMAIN_ID (1..100) reserved for this test, and localhost-only discovery."""
    domain, handle = _lock_domain(os.getpid() * 7 + next(_COUNTER))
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


@pytest.fixture(scope="session")
def ros_harness():
    """The harness helpers as one namespace (import-mode independent): those above and the
    planner set-ups (:func:`planner_system`, :class:`PlannerProbe`, :func:`start_executable`,
    :func:`reserve_domain`)."""
    return _namespace()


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
