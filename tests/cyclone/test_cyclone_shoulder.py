"""Eclipse Cyclone DDS (the `cyclonedds` Python package: no ROS, no rclpy, its own DDS implementation) against our
RustDDS nodes, over DDS on this machine. Run in its own venv (launch_scripts/setup_cyclone_env.sh;
`launch_scripts/test.sh` runs it as its last step):

- it reads `/shoulder/actuator_states` (sensor_msgs/JointState, DDS topic `rt/shoulder/actuator_states`) of
  `continuum launch shoulder` at the control rate: >= 800 samples in one second of arrivals, four legs, finite;
- it drives the controller with `continuum_msgs/ShoulderSetpoint` samples it publishes on `/shoulder/setpoint`:
  `/shoulder/controller_state` then reports `setpoint_source` "external" and desired angles equal to ours.

The message structs below are written by hand from the `.msg` files (ROS 2's DDS type names
`pkg::msg::dds_::Name_`, rt/ topic prefix): a CDR layout mismatch would decode garbage, so the checks on decoded
values test the layout too. The system is started and stopped (its whole process group) by the test itself.
"""


import math
import os
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from cyclonedds.core import Qos, Policy
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl import types as t
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

REPO = Path(__file__).resolve().parents[2]
# Cyclone DDS picks one interface (eth0 here) and discovers by multicast on it; our RustDDS participants announce
# themselves by multicast on loopback and by unicast to 127.0.0.1 (participant indices 0-11), so Cyclone must use
# loopback and have 127.0.0.1 as a peer — what a user on the same host configures too (README, "Cyclone DDS").
CYCLONEDDS_URI = ("<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\"/></Interfaces></General>"
                  "<Discovery><ParticipantIndex>auto</ParticipantIndex><Peers><Peer address=\"127.0.0.1\"/></Peers>"
                  "</Discovery></Domain></CycloneDDS>")
os.environ.setdefault("CYCLONEDDS_URI", CYCLONEDDS_URI)
BIN = Path(os.environ.get("CONTINUUM_BIN", REPO / "target" / "release" / "continuum"))


@dataclass
class Time_(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: t.int32
    nanosec: t.uint32


@dataclass
class Header_(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time_
    frame_id: str


@dataclass
class JointState_(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header_
    name: t.sequence[str]
    position: t.sequence[t.float64]
    velocity: t.sequence[t.float64]
    effort: t.sequence[t.float64]


@dataclass
class ShoulderSetpoint_(IdlStruct, typename="continuum_msgs::msg::dds_::ShoulderSetpoint_"):
    header: Header_
    angles: t.array[t.float64, 3]
    rates: t.array[t.float64, 3]
    accelerations: t.array[t.float64, 3]


@dataclass
class ShoulderControllerState_(IdlStruct, typename="continuum_msgs::msg::dds_::ShoulderControllerState_"):
    header: Header_
    desired_angles: t.array[t.float64, 3]
    desired_rates: t.array[t.float64, 3]
    estimated_angles: t.array[t.float64, 3]
    estimated_rates: t.array[t.float64, 3]
    tracking_error: t.array[t.float64, 3]
    fk_residual: t.float64
    lvdt_fault: bool
    commanded_forces: t.array[t.float64, 4]
    measured_forces: t.array[t.float64, 4]
    mode: t.uint8
    mode_name: str
    setpoint_source: str


def _wait(pred, timeout: float, what: str):
    """Poll pred() until truthy (returned); fail naming `what` after `timeout` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(0.005)
    pytest.fail(f"timed out after {timeout:.0f} s waiting for {what}")


@pytest.fixture
def shoulder(tmp_path):
    """`continuum launch shoulder` on a private domain, stopped (its whole process group) whatever happens."""
    if not BIN.exists():
        pytest.fail(f"{BIN} is missing: run `cargo build --release --bins` first")
    domain = 150 + os.getpid() % 50
    log = open(tmp_path / "launch.log", "w")
    proc = subprocess.Popen([str(BIN), "launch", "shoulder", "--no-status"], cwd=REPO, stdout=log,
                            stderr=subprocess.STDOUT, env=dict(os.environ, ROS_DOMAIN_ID=str(domain)),
                            start_new_session=True)
    try:
        yield domain, proc, tmp_path / "launch.log"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        log.close()


def test_this_environment_has_no_ros():
    """The point of this test file: no rclpy, no ROS client library, only Cyclone DDS."""
    with pytest.raises(ImportError):
        import rclpy  # noqa: F401


def test_cyclone_reads_the_states_at_1khz_and_drives_the_controller(shoulder):
    domain, proc, log = shoulder
    dp = DomainParticipant(domain)
    reliable = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)), Policy.History.KeepLast(100))
    states = DataReader(dp, Topic(dp, "rt/shoulder/actuator_states", JointState_), qos=reliable)
    ctl = DataReader(dp, Topic(dp, "rt/shoulder/controller_state", ShoulderControllerState_), qos=reliable)
    setpoint = DataWriter(dp, Topic(dp, "rt/shoulder/setpoint", ShoulderSetpoint_),
                          qos=Qos(Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)), Policy.History.KeepLast(10)))

    # 1. the leg states at the control rate: count arrivals over one second once they flow
    _wait(lambda: proc.poll() is None and states.take(N=100), 30.0, "the first /shoulder/actuator_states")
    got, t0 = [], time.monotonic()
    while time.monotonic() - t0 < 1.0:
        got += states.take(N=1000)
        time.sleep(0.01)
    print(f"cyclonedds: {len(got)} /shoulder/actuator_states samples in 1 s")
    assert len(got) >= 800, f"{len(got)} samples in 1 s (1 kHz expected)\n{log.read_text()[-2000:]}"
    for s in got[-10:]:
        assert list(s.name) == ["leg1", "leg2", "leg3", "leg4"], s.name
        assert len(s.position) == len(s.velocity) == len(s.effort) == 4
        assert all(math.isfinite(v) and 0.05 < v < 1.0 for v in s.position), s.position
        assert s.header.stamp.sec > 0

    # 2. our setpoint drives the controller: a constant tilt, published at 200 Hz until the controller reports it
    want = (0.05, -0.03, 0.02)

    def published_and_reported():
        now = time.time()
        setpoint.write(ShoulderSetpoint_(
            header=Header_(stamp=Time_(sec=int(now), nanosec=int((now % 1) * 1e9)), frame_id="shoulder_base"),
            angles=list(want), rates=[0.0] * 3, accelerations=[0.0] * 3))
        time.sleep(0.005)
        for s in ctl.take(N=1000):
            if s.setpoint_source == "external" and all(abs(a - b) < 1e-12 for a, b in zip(s.desired_angles, want)):
                return s
        return None

    s = _wait(published_and_reported, 30.0, "the controller to take the Cyclone DDS setpoint")
    print(f"cyclonedds: controller mode {s.mode_name}, desired {list(s.desired_angles)}, source {s.setpoint_source}")
    assert s.mode_name in ("computed_torque", "pd"), s.mode_name
    assert all(math.isfinite(v) for v in s.commanded_forces), s.commanded_forces
