"""A parameter-set storm from rclpy during control, against each controller (shoulder_controller,
boundary_damper, continuum_torques) under its own `continuum launch <system>`: 500 sets paced at 100 per second,
half of them invalid (out of range, wrong type, read-only, not an allowed value, undeclared, and for the shoulder a
cross-field violation). Every invalid set is refused with a reason and changes nothing; every valid one takes
effect; afterwards every parameter but the one set validly is what it was before the storm; the loop keeps its
rate, judged by the controller's own cumulative cycle counter in /diagnostics (not by how many state messages
this Python process manages to take while it also sends the storm), and never enters its safe state (its own
`safe_cycles` counter in /diagnostics, and every state message we received)."""

import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from continuum_msgs.msg import ModuleWrenches, RodControllerState, ShoulderControllerState
from harness import DISCOVERY_TIMEOUT, T_DIAGNOSTICS, ParamClient, diag_for, stamp_s, wait_future, wait_until

SETS = 500
SET_RATE_HZ = 100.0
D, S, B = Parameter.Type.DOUBLE, Parameter.Type.STRING, Parameter.Type.BOOL

# system: (controller node, its state topic and type, the state's safe mode, the valid kp values it alternates
# between, the invalid sets)
CASES = {
    "shoulder": ("shoulder_controller", "/shoulder/controller_state", ShoulderControllerState,
                 ShoulderControllerState.MODE_SAFE, [38.0, 42.0], [
                     [Parameter("kp", D, -5.0)],                  # out of range
                     [Parameter("kv", S, "fast")],                # wrong type
                     [Parameter("force_min", D, 2000.0)],         # above force_max: the cross-field check
                     [Parameter("rate_hz", D, 500.0)],            # read-only
                     [Parameter("mode", S, "banana")],            # not one of the allowed values
                     [Parameter("no_such_gain", D, 1.0)],         # undeclared
                 ]),
    "rod": ("boundary_damper", "/rod/controller_state", RodControllerState, RodControllerState.MODE_SAFE,
            [0.14, 0.16], [
                [Parameter("kp", D, -1.0)],                       # out of range
                [Parameter("kd", S, "soft")],                     # wrong type
                [Parameter("torque_limit", D, 0.0)],              # below its range
                [Parameter("tension_filter_hz", D, 50.0)],        # read-only
                [Parameter("rate_hz", D, 500.0)],                 # read-only
                [Parameter("no_such_gain", D, 1.0)],              # undeclared
            ]),
    "snake": ("continuum_torques", "/snake/module_wrenches", ModuleWrenches, ModuleWrenches.MODE_SAFE,
              [3900.0, 4100.0], [
                  [Parameter("kp", D, -1.0)],                     # out of range
                  [Parameter("kd", S, "soft")],                   # wrong type
                  [Parameter("feedforward", D, 1.0)],             # wrong type (a bool)
                  [Parameter("model", S, "banana")],              # not one of the allowed values
                  [Parameter("modules", Parameter.Type.INTEGER, 12)],  # read-only
                  [Parameter("no_such_gain", D, 1.0)],            # undeclared
              ]),
}


def all_answered(futures, timeout):
    """Wait until every set has its reply; else fail naming the sets that got none."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if all(f.done() for _, _, f in futures):
            return
        time.sleep(0.05)
    missing = [(k, "valid kp" if v else f"{w[0].name} = {w[0].value}") for k, (v, w, f) in enumerate(futures)
               if not f.done()]
    raise AssertionError(f"{len(missing)} of {len(futures)} sets never answered within {timeout:.0f} s: {missing[:10]}")


def reports(diags, name, since_seq):
    """(stamp s, dict) of every diagnostics report of node `name` since `since_seq`."""
    out = []
    for smp in diags.samples(after=since_seq):
        d = diag_for(smp.msg, name)
        if d is not None:
            out.append((stamp_s(smp.msg.header), d))
    return out


def counter(d, key):
    return int(float(d[key]))


def rate_between(a, b):
    """Cycles per second of the node's own loop between two of its reports."""
    (ta, da), (tb, db) = a, b
    return (counter(db, "cycles") - counter(da, "cycles")) / (tb - ta)


@pytest.fixture(params=list(CASES))
def system(request, node, tmp_path):
    from conftest import launch_system

    sut = launch_system(node, tmp_path, request.param)
    yield request.param, sut
    died = not sut.alive()
    code = sut.stop()
    if died:
        pytest.fail(f"{request.param} died during the test (exit {code})\n{sut.log_tail()}", pytrace=False)


def test_parameter_storm_changes_only_what_is_valid_and_keeps_the_rate(node, system, probe, metrics):
    name, sut = system
    ctl, topic, msg_type, mode_safe, good_kp, invalid = CASES[name]
    state = probe(msg_type, topic)
    diags = probe(DiagnosticArray, T_DIAGNOSTICS)
    wait_until(lambda: state.seq > 100, DISCOVERY_TIMEOUT, f"{topic}")
    pc = ParamClient(node, ctl)
    pc.wait_ready()
    names = sorted(pc.list())
    before = pc.get(*names)
    assert "kp" in before and before["kp"] not in good_kp, (before.get("kp"), good_kp)
    # the client's own reply reader keeps 1000 (rclpy's default for services keeps 10: a Python executor that falls
    # a second behind the replies of a 100/s storm — CI, 2 cores — loses all but the newest 10, which is rclpy's
    # limit, not the node's: 77 of 500 went missing so once)
    c = AsyncParameterClient(node, ctl, qos_profile=QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
        history=HistoryPolicy.KEEP_LAST))
    assert c.wait_for_services(timeout_sec=DISCOVERY_TIMEOUT), "parameter services"

    # the loop's own rate on this machine right now without the storm (a shared VM's capacity moves between
    # minutes): its cycle counter over >= 3 s of reports just before
    seq_q = diags.seq
    wait_until(lambda: (lambda r: len(r) >= 2 and r[-1][0] - r[0][0] >= 3.0)(reports(diags, ctl, seq_q)), 20.0,
               f"3 s of {ctl}'s diagnostics before the storm")
    quiet = reports(diags, ctl, seq_q)
    quiet_hz = rate_between(quiet[0], quiet[-1])
    quiet_overruns = counter(quiet[-1][1], "overruns") - counter(quiet[0][1], "overruns")
    seq0 = diags.seq
    state_seq0 = state.seq
    t0 = time.time()
    futures = []
    # a count, not a clock: 500 sets, the k-th sent at t0 + k / 100 s (no sooner), however long the machine takes
    for k in range(SETS):
        lag = t0 + k / SET_RATE_HZ - time.time()
        if lag > 0:
            time.sleep(lag)
        if k % 2 == 0:
            v = good_kp[(k // 2) % 2]
            futures.append((True, v, c.set_parameters([Parameter("kp", D, v)])))
        else:
            p = invalid[(k // 2) % len(invalid)]
            futures.append((False, p, c.set_parameters(p)))
    t1 = time.time()
    last_valid = None
    n_ok = n_refused = 0
    # every set is answered (a reply the node never sent or DDS lost is a failure in itself, named here)
    all_answered(futures, 20.0)
    for is_valid, what, f in futures:
        res = wait_future(f, 1, "a set_parameters reply").results[0]
        if is_valid:
            assert res.successful, f"{ctl}: valid kp = {what} refused: {res.reason}"
            n_ok += 1
            last_valid = what
        else:
            assert not res.successful, f"{ctl}: invalid set {what[0].name} = {what[0].value} accepted"
            assert res.reason, f"{ctl}: the refusal of {what[0].name} gives no reason"
            n_refused += 1
    t_replied = time.time()
    after = pc.get(*names)
    assert after["kp"] == last_valid, f"{ctl}: kp = {after['kp']}, the last valid set was {last_valid}"
    changed = {n: (before[n], after[n]) for n in names if n != "kp" and before[n] != after[n]}
    assert not changed, f"{ctl}: parameters changed by refused sets: {changed}"
    assert sorted(pc.list()) == names, f"{ctl}: the parameter list changed"

    # the loop through the storm: its own counters between the last report before it and the first after it
    wait_until(lambda: any(t > t_replied for t, _ in reports(diags, ctl, seq0)), 10.0,
               f"a report of {ctl} after the storm")
    during = reports(diags, ctl, seq_q)
    first = [r for r in during if r[0] <= t0][-1]
    last = [r for r in during if r[0] >= t_replied][0]
    hz = rate_between(first, last)
    overruns = counter(last[1], "overruns") - counter(first[1], "overruns")
    safe_cycles = counter(last[1], "safe_cycles") - counter(first[1], "safe_cycles")
    safe_msgs = sum(1 for s in state.samples(after=state_seq0) if s.msg.mode == mode_safe)
    set_rate = SETS / (t1 - t0)
    metrics[f"param_storm_{name}"] = (
        f"{n_ok} valid + {n_refused} invalid sets at {set_rate:.0f}/s, all replied {t_replied - t1:.2f} s after "
        f"the last; loop {hz:.1f} cycles/s ({quiet_hz:.1f} before), {overruns} overruns ({quiet_overruns} in the "
        f"{quiet[-1][0] - quiet[0][0]:.0f} s before)")
    assert n_ok == SETS // 2 and n_refused == SETS // 2, (n_ok, n_refused)
    # paced by a deadline per set, the storm runs at 100/s unless this process was starved for seconds
    assert set_rate >= 0.8 * SET_RATE_HZ, f"the storm reached only {set_rate:.0f} sets/s"
    # 1 kHz, or (on a VM that gives fewer than 950 cycles/s even without the storm) at least 95 % of the quiet
    # rate just before
    assert hz >= min(950.0, 0.95 * quiet_hz), (
        f"{ctl}: {hz:.0f} cycles/s during the storm, {quiet_hz:.0f} just before without it")
    assert safe_cycles == 0 and safe_msgs == 0, (
        f"{ctl}: safe state during the storm ({safe_cycles} safe cycles counted by the node, {safe_msgs} safe "
        f"state messages received)")
