"""Hostile input on every input topic of the whole graph (`continuum launch all`, the seven nodes in one container):
rclpy publishes undecodable CDR (empty, random, truncated, huge sequence and string lengths, wrong encapsulation,
bit flips of valid messages) and an oversized but valid JointState (100 000 names) on every JointState input.
Nothing crashes; the container's memory stays flat; every node keeps its loop rate (its own cycle counter in
`/diagnostics`; its `overruns` are reported); the samples are counted in
`/diagnostics` (`inputs_undecodable` + `inputs_dropped`); every input topic's subscription warns, at least once and
at most once per 2 s, not once per sample; a bit-flipped message that happens to decode and pass validation is
still finite and in range by construction, so no actuator command (all three systems') is ever non-finite.
`/clock` and the parameter services' request topics: `tests/hostile_services.rs` (rclpy cannot send garbage there)."""

import math
import os
import random
import re
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from continuum_msgs.msg import BackboneSetpoint, ModuleWrenches, RodControllerState, ShoulderControllerState, ShoulderSetpoint
from harness import DISCOVERY_TIMEOUT, PRODUCT_QOS, T_DIAGNOSTICS, all_finite, diag_for, stamp_s, wait_until

# every topic a node of ours subscribes to, with its type and the node(s) reading it
INPUTS = {
    "/shoulder/actuator_states": (JointState, ["shoulder_controller"]),
    "/shoulder/actuator_commands": (JointState, ["shoulder_hardware"]),
    "/shoulder/setpoint": (ShoulderSetpoint, ["shoulder_controller"]),
    "/rod/actuator_states": (JointState, ["boundary_damper"]),
    "/rod/actuator_commands": (JointState, ["rod_hardware"]),
    "/rod/setpoint": (Float64, ["boundary_damper"]),
    "/snake/actuator_states": (JointState, ["continuum_torques"]),
    "/snake/actuator_commands": (JointState, ["snake_hardware"]),
    "/snake/backbone_setpoint": (BackboneSetpoint, ["continuum_torques"]),
    "/snake/tip_goal": (PointStamped, ["backbone_setpoints"]),
}
NODES = ["shoulder_hardware", "shoulder_controller", "backbone_setpoints", "snake_hardware", "continuum_torques",
         "rod_hardware", "boundary_damper"]
CDR_LE = b"\x00\x01\x00\x00"


def valid(msg_type):
    m = msg_type()
    if hasattr(m, "name"):
        m.name = ["leg1", "leg2", "leg3", "leg4"]
        m.position = [0.1, 0.2, 0.3, 0.4]
        m.effort = [1.0, 2.0, 3.0, 4.0]
    if hasattr(m, "header"):
        m.header.frame_id = "hostile"
    return serialize_message(m)


def payloads(msg_type, rng):
    v = valid(msg_type)
    out = [b"", CDR_LE, CDR_LE + b"\x00", b"\xff\xff\x00\x00" + v[4:], b"\x00\x05\x00\x00" + v[4:]]
    out += [CDR_LE + bytes(rng.getrandbits(8) for _ in range(n)) for n in (1, 7, 64, 513)]
    out += [v[: max(4, len(v) * k // 4)] for k in (1, 2, 3)]  # truncated
    # huge lengths: the first 4-byte field after the header stamp (frame_id length, or a sequence length)
    huge = bytearray(v)
    if len(huge) >= 16:
        huge[12:16] = (0x7FFFFFF0).to_bytes(4, "little")
    out.append(bytes(huge))
    huge2 = bytearray(v)
    if len(huge2) >= 8:
        huge2[4:8] = (0xFFFFFFFF).to_bytes(4, "little")
    out.append(bytes(huge2))
    for _ in range(12):  # bit flips
        b = bytearray(v)
        i = rng.randrange(4, len(b)) if len(b) > 4 else 0
        b[i] ^= 1 << rng.randrange(8)
        out.append(bytes(b))
    return out


def rss_kib(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def container_pid(sut):
    for p in os.listdir("/proc"):
        if not p.isdigit():
            continue
        try:
            cmd = open(f"/proc/{p}/cmdline", "rb").read().decode(errors="replace")
            st = open(f"/proc/{p}/stat").read()
        except OSError:
            continue
        if "continuum_container" in cmd and int(st.rsplit(")", 1)[1].split()[1]) == sut.proc.pid:
            return int(p)
    return None


def counts(diags, since_seq):
    """Per node: the latest inputs_undecodable + inputs_dropped."""
    out = {}
    for s in diags.samples(after=since_seq):
        for n in NODES:
            d = diag_for(s.msg, n)
            if d is not None:
                out[n] = int(float(d.get("inputs_undecodable", 0))) + int(float(d.get("inputs_dropped", 0)))
    return out


@pytest.fixture
def graph(node, tmp_path):
    from conftest import launch_system

    sut = launch_system(node, tmp_path, "all")
    yield sut
    died = not sut.alive()
    code = sut.stop()
    if died:
        pytest.fail(f"the graph died during the test (exit {code})\n{sut.log_tail()}", pytrace=False)


def cycles(diags, since_seq):
    """Per node: (header stamp s, cumulative `cycles`, cumulative `overruns`) of every diagnostics report since
    `since_seq`."""
    out = {n: [] for n in NODES}
    for smp in diags.samples(after=since_seq):
        for n in NODES:
            d = diag_for(smp.msg, n)
            if d is not None:
                out[n].append((stamp_s(smp.msg.header), int(float(d["cycles"])), int(float(d["overruns"]))))
    return out


def test_hostile_cdr_and_an_oversized_message_change_nothing(node, graph, probe, metrics):
    rng = random.Random(12345)
    diags = probe(DiagnosticArray, T_DIAGNOSTICS)
    states = {t: probe(m, t) for t, m in (("/shoulder/controller_state", ShoulderControllerState),
                                           ("/rod/controller_state", RodControllerState),
                                           ("/snake/module_wrenches", ModuleWrenches))}
    # what reaches the actuators: every value must stay finite
    outputs = {t: probe(JointState, t) for t in ("/shoulder/actuator_commands", "/rod/actuator_commands",
                                                 "/snake/actuator_commands")}
    wait_until(lambda: all(p.seq > 100 for p in states.values()), DISCOVERY_TIMEOUT, "the controllers' states")
    pid = container_pid(graph)
    assert pid, "the container process"
    base = wait_until(lambda: counts(diags, 0) if len(counts(diags, 0)) == len(NODES) else None,
                      DISCOVERY_TIMEOUT, "diagnostics of every node")
    pubs = {}
    for t, (m, _) in INPUTS.items():
        pubs[t] = node.create_publisher(m, t, PRODUCT_QOS)
    for t, p in pubs.items():
        wait_until(lambda: p.get_subscription_count() > 0, DISCOVERY_TIMEOUT, f"our subscriber on {t}")
    big = JointState()  # an oversized but valid JointState: 100 000 names, on every JointState input
    big.name = [f"j{k}" for k in range(100_000)]
    big.effort = [0.0] * 100_000
    sent = refused_by_rmw = 0

    def burst():
        nonlocal sent, refused_by_rmw
        for t, (m, _) in INPUTS.items():
            for b in payloads(m, rng):
                try:
                    pubs[t].publish(b)
                    sent += 1
                except Exception:  # Fast DDS refuses some payloads itself (e.g. an empty one): nothing went out
                    refused_by_rmw += 1
                time.sleep(0.001)
        for t, (m, _) in INPUTS.items():
            if m is JointState:
                pubs[t].publish(big)
                time.sleep(0.02)

    # the loops' own rate on this machine right now, without hostile input: the same counters over >= 3 s of
    # diagnostics just before the bursts (a shared VM's capacity moves between minutes; the bursts must not cost
    # cycles relative to it)
    seq_q = diags.seq
    t_q = time.time()
    wait_until(lambda: all(any(t >= t_q + 3.0 for t, _, _ in v) for v in cycles(diags, seq_q).values()), 15.0,
               "3 s of diagnostics of every node before the bursts")
    quiet = {}
    quiet_overruns = {}
    for n, v in cycles(diags, seq_q).items():
        (ta, ca, oa), (tb, cb, ob) = v[0], v[-1]
        quiet[n] = (cb - ca) / (tb - ta) if tb > ta else float("nan")
        quiet_overruns[n] = (ob - oa) / (tb - ta) if tb > ta else 0.0
    log_before = graph.log_tail(100000).count("\n")
    seq0 = diags.seq
    t_start = time.time()
    # Memory must be bounded, not "never touched": the first bursts fill what DDS keeps (reader caches, a 1.5 MB
    # message's fragments) while the node's statistics rings are still being written for the first time. Bursts
    # until the RSS stops growing (two in a row under 256 KiB, at most 15), then three more: those must not grow it.
    rss = [rss_kib(pid)]
    while len(rss) < 16:
        burst()
        rss.append(rss_kib(pid))
        if len(rss) >= 3 and rss[-1] - rss[-2] < 256 and rss[-2] - rss[-3] < 256:
            break
    rss_a = rss[-1]
    for _ in range(3):
        burst()
    rss_b = rss_kib(pid)
    t_end = time.time()
    # every receiving node reports more refused inputs than before (its diagnostics come once a second)
    seq = diags.seq
    after = wait_until(lambda: (lambda c: c if len(c) == len(NODES) and all(
        c[n] > base[n] for n in {x for _, ns in INPUTS.values() for x in ns}) else None)(counts(diags, seq)),
        10.0, "every receiving node's inputs_undecodable + inputs_dropped to rise")
    graph.check_alive("after the hostile input")
    # the loops kept their rate through the bursts: their own cycle counts between the reports around them
    wait_until(lambda: all(any(t > t_end for t, _, _ in v) for v in cycles(diags, seq0).values()), 10.0,
               "a diagnostics report of every node after the bursts")
    rates = {}
    overruns = {}
    for n, v in cycles(diags, seq0).items():
        before = [x for x in v if x[0] <= t_start + 0.5]
        later = [x for x in v if x[0] >= t_end]
        (ta, ca, oa), (tb, cb, ob) = (before[-1] if before else v[0]), later[0]
        rates[n] = (cb - ca) / (tb - ta)
        overruns[n] = (ob - oa, tb - ta)
    # no actuator command the graph published during all this has a non-finite value. The probes also get this
    # test's own hostile samples on the command topics (stamp 0, a single bit flip of which is a power of two
    # seconds, never within a day of now): only the graph's, stamped with the system clock, are judged
    now = time.time()
    for t, p in outputs.items():
        ours = [s.msg for s in p.samples() if abs(stamp_s(s.msg.header) - now) < 86400.0]
        assert len(ours) > 100, f"{t}: only {len(ours)} messages of the graph received during the test"
        bad = [m for m in ours if not (all_finite(m.position) and all_finite(m.velocity) and all_finite(m.effort))]
        assert not bad, f"{t}: {len(bad)} messages with a non-finite value, e.g. {bad[0]}"
    bad = [s.msg for s in states["/shoulder/controller_state"].samples() if not all_finite(s.msg.commanded_forces)]
    assert not bad, "/shoulder/controller_state: non-finite commanded forces"
    # warnings: throttled to one per subscription per 2 s
    log = graph.log_tail(100000).splitlines()[log_before:]
    warn = [l for l in log if "WARN" in l and ("undecodable" in l or "dropped a message" in l)]
    per_topic = {t: sum(1 for l in warn if t in l) for t in INPUTS}
    window = t_end - t_start
    limit = math.ceil(window / 2.0) + 2
    metrics["hostile_payloads_sent"] = f"{sent} ({refused_by_rmw} refused by Fast DDS itself) in {window:.1f} s"
    metrics["hostile_refused_per_node"] = {n: after[n] - base[n] for n in after}
    metrics["hostile_rss_kib"] = f"{rss[0]} before, {rss_a} after {len(rss) - 1} bursts (settled), +{rss_b - rss_a} over 3 more"
    metrics["hostile_loop_rate_hz_during"] = {n: round(r, 1) for n, r in rates.items()}
    metrics["hostile_warn_lines_per_topic"] = per_topic
    metrics["hostile_loop_rate_hz_before"] = {n: round(r, 1) for n, r in quiet.items()}
    metrics["hostile_overruns_during_vs_quiet"] = {
        n: f"{o} in {span:.0f} s ({quiet_overruns[n]:.2f}/s before)" for n, (o, span) in overruns.items()}
    for n, r in rates.items():
        # 1 kHz, or (on a VM that gives less than 950 cycles/s even without hostile input) at least 95 % of the
        # quiet rate measured just before
        assert r >= min(950.0, 0.95 * quiet[n]), (
            f"{n}: {r:.0f} cycles/s during the hostile bursts, {quiet[n]:.0f} just before without them")
    for t, n in per_topic.items():
        # every input topic got undecodable samples in every burst: its subscription warned, and throttled
        assert 1 <= n <= limit, f"{t}: {n} warning lines in {window:.1f} s (throttled: at least 1, at most {limit})"
    # overruns during the bursts are reported, not asserted: this process's own sending (3600 payloads and six
    # 1.5 MB messages in 20 s, on a 2-core machine) takes CPU from the loops, so they count our load as much as
    # any cost of the input. That an oversized JointState is refused after reading max + 1 names, whatever its
    # size, is checked in `bus::msgs::tests::joint_state_seed_refuses_100000_names_from_their_first_2_kb`.
    assert rss_b - rss_a <= 1024, f"the container's RSS grew by {rss_b - rss_a} KiB over 3 more bursts ({rss})"
