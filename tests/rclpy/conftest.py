"""pytest fixtures for the rclpy tests: one ROS domain per test session, an rclpy context spinning in a thread,
a fresh test node per test, and the system under test started per test in its own process group.

Run through launch_scripts/test.sh, or by hand:
    launch_scripts/setup_ros_env.sh && source launch_scripts/ros_env.sh && pytest tests/rclpy
Knobs: CONTINUUM_TEST_DOMAIN_ID (default: random in 1..101), CONTINUUM_BIN (default target/release/continuum),
CONTINUUM_TEST_DISCOVERY_TIMEOUT (s, default 20).
"""

from __future__ import annotations

import json
import os
import random
import sys
import threading
import time
import uuid
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))


# ---------------------------------------------------------------------------------------------------------------
# Session set-up: environment check and ROS domain, before anything touches rclpy.

_ENV_HELP = "source launch_scripts/ros_env.sh first (after launch_scripts/setup_ros_env.sh), or run launch_scripts/test.sh"


def _pick_domain() -> int:
    v = os.environ.get("CONTINUUM_TEST_DOMAIN_ID")
    if v:
        return int(v)
    # Random, so parallel test sessions on one machine do not see each other. 1..101, not 100..232: with the
    # RTPS port formula (7400 + 250·domain + ...) domains above 101 put DDS ports inside Linux's ephemeral port
    # range (32768-60999), where they can collide with ports the kernel hands out to other sockets.
    return random.SystemRandom().randint(1, 101)


def pytest_configure(config):
    problems = []
    if os.environ.get("RMW_IMPLEMENTATION") != "rmw_fastrtps_cpp":
        problems.append(f"RMW_IMPLEMENTATION={os.environ.get('RMW_IMPLEMENTATION')!r} (want rmw_fastrtps_cpp)")
    if "continuum_msgs" not in os.environ.get("AMENT_PREFIX_PATH", ""):
        problems.append("AMENT_PREFIX_PATH does not contain continuum_msgs")
    try:
        import rclpy  # noqa: F401
        from continuum_msgs.msg import ShoulderControllerState  # noqa: F401
    except Exception as e:  # ImportError or a missing shared library
        problems.append(f"cannot import rclpy / continuum_msgs: {e!r}")
    if problems:
        raise pytest.UsageError("the ROS 2 test environment is not active:\n  - " + "\n  - ".join(problems) + "\n" + _ENV_HELP)

    domain = _pick_domain()
    os.environ["ROS_DOMAIN_ID"] = str(domain)  # read by rclpy.init and inherited by the system under test
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_LOCALHOST_ONLY", "1")
    config._continuum_domain = domain
    config._continuum_metrics = {}


def pytest_report_header(config):
    return [
        f"continuum: ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} RMW={os.environ.get('RMW_IMPLEMENTATION')} "
        f"discovery_range={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')} bin={_bin_path()}"
    ]


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    metrics = getattr(config, "_continuum_metrics", {})
    try:
        from harness import RESENDS

        if RESENDS:
            metrics["service_requests_resent"] = dict(RESENDS)
    except ImportError:
        pass
    if _NAME_STATS["starts"]:
        metrics["system_starts_with_node_names_missing"] = f"{_NAME_STATS['names_missing']} of {_NAME_STATS['starts']}"
        metrics["system_restarts_for_discovery"] = _NAME_STATS["discovery_restarts"]
    if not metrics:
        return
    terminalreporter.section("continuum rclpy measurements")
    for k in sorted(metrics):
        terminalreporter.write_line(f"{k}: {metrics[k]}")
    out = Path(os.environ.get("CONTINUUM_BUILD_DIR", REPO / "target" / "ros")) / "rclpy-metrics.json"
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(metrics, indent=2, sort_keys=True, default=str))
        terminalreporter.write_line(f"(written to {out})")
    except OSError as e:
        terminalreporter.write_line(f"(could not write {out}: {e})")


@pytest.fixture(scope="session")
def metrics(request):
    """A dict the tests put measurements in; printed at the end of the run and written as JSON."""
    return request.config._continuum_metrics


# ---------------------------------------------------------------------------------------------------------------
# rclpy: one context per session, spun by one executor thread; one node per test.


@pytest.fixture(scope="session")
def ros_context():
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    executor = SingleThreadedExecutor(context=ctx)
    stop = threading.Event()

    def spin():
        while not stop.is_set() and ctx.ok():
            try:
                executor.spin_once(timeout_sec=0.05)
            except Exception as e:  # keep spinning; a callback error is reported by the test that waits on it
                if not stop.is_set():
                    print(f"[conftest] executor: {e!r}", file=sys.stderr)

    th = threading.Thread(target=spin, name="rclpy-executor", daemon=True)
    th.start()
    yield ctx, executor
    stop.set()
    th.join(timeout=5)
    executor.shutdown(timeout_sec=2)
    rclpy.shutdown(context=ctx)


@pytest.fixture
def node(ros_context):
    """A fresh rclpy node for this test, spun by the session executor."""
    import rclpy

    ctx, executor = ros_context
    n = rclpy.create_node(f"continuum_test_{uuid.uuid4().hex[:8]}", context=ctx)
    executor.add_node(n)
    yield n
    executor.remove_node(n)
    n.destroy_node()


# ---------------------------------------------------------------------------------------------------------------
# The system under test


def _bin_path() -> Path:
    return Path(os.environ.get("CONTINUUM_BIN", REPO / "target" / "release" / "continuum"))


_NAME_STATS = {"starts": 0, "names_missing": 0, "discovery_restarts": 0}


# What each system starts: its node names, the topics the tests use, and the executables it needs.
SYSTEMS = {
    "shoulder": (
        ("shoulder_hardware", "shoulder_controller"),
        ("/shoulder/actuator_states", "/shoulder/actuator_commands", "/shoulder/controller_state"),
        ("fake_hardware", "shoulder_controller"),
    ),
    "rod": (
        ("rod_hardware", "boundary_damper"),
        ("/rod/actuator_states", "/rod/actuator_commands", "/rod/controller_state", "/rod/shape_marker"),
        ("fake_hardware", "boundary_damper"),
    ),
    "backbone": (
        ("backbone_setpoints",),
        ("/snake/backbone_setpoint", "/snake/backbone_marker"),
        ("backbone_setpoints",),
    ),
    "snake": (
        ("backbone_setpoints", "snake_hardware", "continuum_torques"),
        ("/snake/backbone_setpoint", "/snake/actuator_states", "/snake/actuator_commands", "/snake/module_wrenches"),
        ("backbone_setpoints", "fake_hardware", "continuum_torques"),
    ),
    "spatial": (
        ("spatial_setpoints", "spatial_hardware", "spatial_torques"),
        # (not the 1 kHz setpoint and wrenches: rclpy takes ~1.2 ms to deserialize one, and the readiness probe
        # subscribes every listed topic at once)
        ("/spatial/actuator_commands", "/spatial/backbone_marker", "/spatial/legs_marker"),
        ("spatial_setpoints", "fake_hardware", "spatial_torques"),
    ),
    # the whole graph in one container process (config/launch/all.yaml)
    "all": (
        ("shoulder_hardware", "shoulder_controller", "backbone_setpoints", "snake_hardware", "continuum_torques",
         "rod_hardware", "boundary_damper", "spatial_setpoints", "spatial_hardware", "spatial_torques"),
        ("/shoulder/controller_state", "/rod/controller_state", "/snake/module_wrenches",
         "/shoulder/actuator_states", "/rod/actuator_states", "/snake/actuator_states",
         "/spatial/actuator_commands"),
        ("continuum_container",),
    ),
}


def _silent_topics(node, topics, timeout):
    """Subscribe to each topic (its advertised type) and return those on which nothing arrived within timeout."""
    import importlib

    from harness import PRODUCT_QOS, topic_types

    got = {t: 0 for t in topics}
    types = topic_types(node)
    subs = []
    for t in topics:
        pkg, _, name = types[t][0].split("/")
        cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
        subs.append(node.create_subscription(cls, t, lambda m, t=t: got.__setitem__(t, got[t] + 1), PRODUCT_QOS))
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline and not all(got.values()):
            time.sleep(0.02)
        return [t for t, c in got.items() if not c]
    finally:
        for sub in subs:
            node.destroy_subscription(sub)


def _wait_ready(node, sut, log, nodes, topics):
    """Wait until the endpoints the tests use are discovered: the nodes' parameter services and their topics.
    Node *names* (`ros_discovery_info`) are not waited for here, only recorded by the caller."""
    from harness import DISCOVERY_TIMEOUT, node_names, topic_types

    want_services = {f"/{n}/{srv}" for n in nodes
                     for srv in ("list_parameters", "get_parameters", "set_parameters")}
    want_topics = set(topics)
    deadline = time.monotonic() + DISCOVERY_TIMEOUT
    while True:
        if not sut.alive():
            sut.stop()
            pytest.fail(
                f"`{' '.join(sut.args)}` exited with code {sut.proc.returncode} during start-up\n"
                f"--- last lines of {log} ---\n{sut.log_tail()}",
                pytrace=False,
            )
        services = {name for name, _ in node.get_service_names_and_types()}
        topics = set(topic_types(node))
        if want_services <= services and want_topics <= topics:
            # the same interop issue also shows as a topic in the graph (its subscribers were discovered) whose
            # writer rclpy never matched: no data ever arrives. Ready means data flows on every topic.
            silent = _silent_topics(node, sorted(want_topics), max(5.0, deadline - time.monotonic()))
            if not silent:
                return True, ""
            return False, (
                f"no data arrived on {silent} within {DISCOVERY_TIMEOUT:.0f} s although the topics are in the graph "
                f"(ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')}), twice\n--- last lines of {log} ---\n"
                f"{sut.log_tail()}"
            )
        if time.monotonic() > deadline:
            return False, (
                f"the system's endpoints did not appear within {DISCOVERY_TIMEOUT:.0f} s, twice "
                f"(ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')}); missing services "
                f"{sorted(want_services - services)}, missing topics {sorted(want_topics - topics)}; node names "
                f"seen: {sorted(node_names(node))}. Does the Rust side read ROS_DOMAIN_ID and keep discovery on "
                f"loopback?\n--- last lines of {log} ---\n{sut.log_tail()}"
            )
        time.sleep(0.05)


def launch_system(node, tmp_path, system: str = "shoulder", extra_args=(), command=None):
    """Start `continuum launch <system>` (or `command`, a list starting with one of our executables' names, with
    the system's node names and topics); wait until its endpoints are discovered. Returns SystemUnderTest."""
    from harness import SystemUnderTest, node_names

    nodes, topics, exes = SYSTEMS[system]
    binary = _bin_path()
    missing = [str(p) for p in (binary, *(binary.with_name(e) for e in exes)) if not p.is_file()]
    if missing:
        pytest.fail(
            "the system under test is not built: missing " + ", ".join(missing) + "\n"
            "build it with `cargo build --release --bins` (launch_scripts/test.sh does), or set CONTINUUM_BIN",
            pytrace=False,
        )
    # Known RustDDS/ros2-client interop issue (see the [foundation] issue note): in a few percent of starts
    # Fast DDS never receives some SEDP publications of one of our participants (a topic and/or its node name
    # stay invisible to rclpy, permanently). The fixture then restarts the system once and counts it
    # (`system_restarts_for_discovery`); a second failure fails the test.
    for attempt in (1, 2):
        log = tmp_path / f"continuum-launch-{system}-{attempt}.log"
        # --no-status: the launcher's own status participant stays out of the graph these tests inspect.
        args = [str(binary), "launch", system, "--no-status", *extra_args] if command is None else [
            str(binary.with_name(command[0])), *command[1:]]
        sut = SystemUnderTest(args, log)
        ready, why = _wait_ready(node, sut, log, nodes, topics)
        if ready:
            break
        sut.stop()
        if attempt == 2:
            pytest.fail(why, pytrace=False)
        _NAME_STATS["discovery_restarts"] += 1
    want_names = {"/" + n for n in nodes}
    deadline = time.monotonic() + 5.0
    # node names: a few more seconds, but only record the outcome
    while not want_names <= node_names(node) and time.monotonic() < deadline:
        time.sleep(0.05)
    stats = _NAME_STATS
    stats["starts"] += 1
    if not want_names <= node_names(node):
        stats["names_missing"] += 1
    return sut


@pytest.fixture
def shoulder(node, tmp_path):
    """`continuum launch shoulder` for this test only; stopped (whole process group) at teardown."""
    sut = launch_system(node, tmp_path, "shoulder")
    yield sut
    died = not sut.alive()
    code = sut.stop()
    if died:
        pytest.fail(
            f"the system under test died during the test (exit code {code})\n"
            f"--- last lines of {sut.log_path} ---\n{sut.log_tail()}",
            pytrace=False,
        )


@pytest.fixture
def rod(node, tmp_path):
    """`continuum launch rod` (paper 003 rod plant + boundary damper) for this test only; stopped at teardown."""
    sut = launch_system(node, tmp_path, "rod")
    yield sut
    died = not sut.alive()
    code = sut.stop()
    if died:
        pytest.fail(
            f"the system under test died during the test (exit code {code})\n"
            f"--- last lines of {sut.log_path} ---\n{sut.log_tail()}",
            pytrace=False,
        )


@pytest.fixture
def rod_hardware_params(node, rod):
    from harness import ROD_HARDWARE_NODE, ParamClient

    c = ParamClient(node, ROD_HARDWARE_NODE)
    c.wait_ready()
    yield c
    c.destroy()


@pytest.fixture
def probe(node):
    """probe(msg_type, topic) -> TopicProbe on the test node; destroyed at teardown."""
    from harness import TopicProbe

    made = []

    def make(msg_type, topic, **kw):
        p = TopicProbe(node, msg_type, topic, **kw)
        made.append(p)
        return p

    yield make
    for p in made:
        p.destroy()


@pytest.fixture
def controller_params(node, shoulder):
    from harness import CONTROLLER_NODE, ParamClient

    c = ParamClient(node, CONTROLLER_NODE)
    c.wait_ready()
    yield c
    c.destroy()


@pytest.fixture
def hardware_params(node, shoulder):
    from harness import HARDWARE_NODE, ParamClient

    c = ParamClient(node, HARDWARE_NODE)
    c.wait_ready()
    yield c
    c.destroy()
