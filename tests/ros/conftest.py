"""Fixtures for the ROS tests: real middleware, on loopback only.

ROS 2: ``ros2_env`` reserves a ROS_DOMAIN_ID for the session, points Fast DDS at the
shipped loopback profile and sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, in this process
(for rclpy probes) and in the environment handed to node subprocesses.

ROS 1: ``rosmaster`` starts a real ``rosmaster --core`` on a free port of 127.0.0.1 with
ROS_MASTER_URI=http://localhost:PORT and ROS_HOSTNAME=localhost, and stops it afterwards.
ROS 1 modules are never imported into this process (their message packages share names
with ROS 2's): ROS 1 work happens in subprocesses.

Tests skip, with the reason, only when the middleware cannot be imported.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import xmlrpc.client
from pathlib import Path

import pytest

from worminator.ros.loopback import (
    free_tcp_port,
    reserve_domain_id,
    ros1_loopback_env,
    ros2_loopback_env,
)

CLI = "import sys; from worminator.cli import main; sys.exit(main())"
ROS1_IMPORT_CHECK = "from worminator.ros.ros1_import import import_rospy; import_rospy()"


def _rclpy_import_error() -> str | None:
    try:
        import rclpy  # noqa: F401
        from geometry_msgs.msg import Twist  # noqa: F401
        from sensor_msgs.msg import LaserScan  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the installation
        return f"rclpy not importable ({exc}); pip install -e '.[ros2]'"
    return None


@pytest.fixture(scope="session")
def ros2_env(tmp_path_factory):
    """Environment for ROS 2 node subprocesses (also applied to this process)."""
    reason = _rclpy_import_error()
    if reason:
        pytest.skip(reason)
    log_dir = tmp_path_factory.mktemp("ros2-log")
    with reserve_domain_id() as domain_id:
        env = ros2_loopback_env(domain_id)
        env["ROS_LOG_DIR"] = str(log_dir)
        saved = {k: os.environ.get(k) for k in env}
        os.environ.update(env)
        try:
            yield {**os.environ, **env, "PYTHONUNBUFFERED": "1"}
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v


@pytest.fixture(scope="session")
def ros1_available():
    """Skip unless ROS 1 (Debian's rospy, rosmaster, rostopic) can be used."""
    for tool in ("rosmaster", "rostopic"):
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} not found; run `bash scripts/install-system-deps.sh`")
    proc = subprocess.run([sys.executable, "-c", ROS1_IMPORT_CHECK], capture_output=True, text=True, timeout=60)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["?"])[-1]
        pytest.skip(f"rospy not importable: {last}")


def _master_up(uri: str) -> bool:
    try:
        code, _, _ = xmlrpc.client.ServerProxy(uri).getSystemState("/worminator_test")
    except OSError:
        return False
    return code == 1


@pytest.fixture
def rosmaster(ros1_available, tmp_path):
    """A real rosmaster on a free loopback port; yields the environment for ROS 1 processes."""
    port = free_tcp_port()
    env = {**os.environ, **ros1_loopback_env(port), "ROS_HOME": str(tmp_path / "ros_home"),
           "ROS_LOG_DIR": str(tmp_path / "ros_log"), "PYTHONUNBUFFERED": "1"}
    log = open(tmp_path / "rosmaster.log", "wb")  # noqa: SIM115 - closed below
    proc = subprocess.Popen(["rosmaster", "--core", "-p", str(port)], env=env,
                            stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    uri = env["ROS_MASTER_URI"]
    deadline = time.monotonic() + 20
    while not _master_up(uri):
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            log.close()
            pytest.fail(f"rosmaster did not start: {(tmp_path / 'rosmaster.log').read_text()[-2000:]}")
        time.sleep(0.05)
    try:
        yield env
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()


class NodeProcess:
    """A ``worminator`` node run as a subprocess, output captured to a file."""

    def __init__(self, args: list[str], env: dict[str, str], log_path: Path) -> None:
        self.args = args
        self.log_path = log_path
        self._log = open(log_path, "wb")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen([sys.executable, "-c", CLI, *args], env=env,
                                     stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True)

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode


@pytest.fixture
def node_processes(tmp_path):
    """Start ``worminator`` node subprocesses; all are stopped (SIGTERM) at teardown."""
    started: list[NodeProcess] = []

    def start(args: list[str], env: dict[str, str]) -> NodeProcess:
        node = NodeProcess(args, env, tmp_path / f"node{len(started)}-{args[0]}-{args[1]}.log")
        started.append(node)
        return node

    yield start
    for node in started:
        node.stop()


@pytest.fixture(scope="session")
def warm_numba():
    """Compile (or load from numba's cache) the brain's and simulator's kernels once, in this
    process, so node subprocesses start in seconds even on a fresh checkout."""
    import numpy as np

    from worminator.ros.brain import BrainCore
    from worminator.ros.params import BRAIN_PARAMS, SIM_PARAMS, resolve
    from worminator.ros.simcore import SimCore

    sim = SimCore(resolve(SIM_PARAMS, {}))
    sim.set_command(0.1, 0.5, 0.0)
    sim.step(0.02, 0.0)
    ranges = sim.scan()
    for motor_map in ("busbice", "differential"):
        brain = BrainCore(resolve(BRAIN_PARAMS, {"motor_map": motor_map}))
        brain.warm_up()
        brain.on_scan(ranges.astype(np.float32), 0.0, np.deg2rad(1.0), 0.12, 3.5, "", 0.0)


class Ros2Probe:
    """An rclpy node in this process that records what it hears (spun in a thread)."""

    def __init__(self) -> None:
        import threading

        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("worminator_test_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self.messages: dict[str, list[tuple[float, object]]] = {}
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._running and self.context.ok():
            self.executor.spin_once(timeout_sec=0.02)

    def listen(self, msg_type, topic: str, qos=10) -> None:
        self.messages.setdefault(topic, [])

        def cb(msg, topic=topic):
            with self.lock:
                self.messages[topic].append((time.time(), msg))

        with self.lock:
            self.node.create_subscription(msg_type, topic, cb, qos)

    def got(self, topic: str) -> list[tuple[float, object]]:
        with self.lock:
            return list(self.messages.get(topic, []))

    def wait_for(self, predicate, timeout: float, what: str, node=None):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = predicate()
            if value:
                return value
            if node is not None and not node.alive():
                pytest.fail(f"node exited while waiting for {what}:\n{node.output()[-3000:]}")
            time.sleep(0.05)
        extra = f"\nnode output:\n{node.output()[-3000:]}" if node is not None else ""
        pytest.fail(f"timed out after {timeout} s waiting for {what}{extra}")

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=2)
        self.executor.shutdown(timeout_sec=1)
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


@pytest.fixture
def ros2_probe(ros2_env):
    probe = Ros2Probe()
    yield probe
    probe.close()
