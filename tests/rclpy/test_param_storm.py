"""A parameter-set storm from rclpy during control: 500 sets at ~100 per second against the shoulder controller,
half of them invalid (out of range, wrong type, a cross-field violation, read-only). Every invalid set is refused
with a reason and changes nothing; every valid one takes effect; the loop keeps its rate (counted by the stamps
of its own state messages) and never enters its safe state."""

import time

from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from continuum_msgs.msg import ShoulderControllerState
from harness import CONTROLLER_NODE, DISCOVERY_TIMEOUT, T_CONTROLLER_STATE, stamp_s, wait_future, wait_until

MODE_SAFE = 3


SETS = 500


def test_parameter_storm_changes_only_what_is_valid_and_keeps_the_rate(node, shoulder, probe, metrics):
    state = probe(ShoulderControllerState, T_CONTROLLER_STATE)
    wait_until(lambda: state.seq > 100, DISCOVERY_TIMEOUT, "controller state")
    c = AsyncParameterClient(node, CONTROLLER_NODE)
    assert c.wait_for_services(timeout_sec=DISCOVERY_TIMEOUT), "parameter services"
    invalid = [
        [Parameter("kp", Parameter.Type.DOUBLE, -5.0)],            # out of range
        [Parameter("kv", Parameter.Type.STRING, "fast")],           # wrong type
        [Parameter("force_min", Parameter.Type.DOUBLE, 2000.0)],    # above force_max: cross-field check
        [Parameter("rate_hz", Parameter.Type.DOUBLE, 500.0)],       # read-only
        [Parameter("mode", Parameter.Type.STRING, "banana")],       # not one of the allowed values
    ]
    good_kp = [38.0, 42.0]
    # the controller's rate right now without the storm (a shared VM's capacity moves between minutes): its
    # states' stamps over 2 s just before
    tq = time.time()
    wait_until(lambda: (lambda l: l is not None and stamp_s(l.msg.header) >= tq + 2.0)(state.last()), 10.0,
               "2 s of controller state before the storm")
    quiet_n = sum(1 for s in state.samples() if tq <= stamp_s(s.msg.header) <= tq + 2.0)
    quiet_hz = quiet_n / 2.0
    t0 = time.time()
    futures = []
    k = 0
    # a count, not a clock: 500 sets (half valid, half invalid) at ~100/s, however long the machine takes
    while k < SETS:
        if k % 2 == 0:
            futures.append((True, good_kp[(k // 2) % 2], c.set_parameters([Parameter("kp", Parameter.Type.DOUBLE, good_kp[(k // 2) % 2])])))
        else:
            futures.append((False, invalid[(k // 2) % len(invalid)], c.set_parameters(invalid[(k // 2) % len(invalid)])))
        k += 1
        time.sleep(0.01)
    t1 = time.time()
    last_valid = None
    n_ok = n_refused = 0
    for is_valid, what, f in futures:
        res = wait_future(f, 20, "a set_parameters reply").results[0]
        if is_valid:
            assert res.successful, f"valid kp = {what} refused: {res.reason}"
            n_ok += 1
            last_valid = what
        else:
            assert not res.successful, f"invalid set {what} accepted"
            assert res.reason, "a refusal gives its reason"
            n_refused += 1
    got = wait_future(c.get_parameters(["kp", "kv", "force_min", "rate_hz", "mode"]), 10, "get").values
    kp, kv, fmin, rate, mode = (v.double_value if v.type == 3 else v.string_value for v in got)
    assert kp == last_valid, f"kp = {kp}, the last valid set was {last_valid}"
    assert mode == "computed_torque" and rate == 1000.0 and fmin < 0.0, (mode, rate, fmin)
    samples = [s.msg for s in state.samples() if t0 <= stamp_s(s.msg.header) <= t1]
    hz = len(samples) / (t1 - t0)
    safe = sum(1 for m in samples if m.mode == MODE_SAFE)
    metrics["param_storm_sets"] = f"{n_ok} valid, {n_refused} invalid in {t1 - t0:.1f} s"
    metrics["param_storm_loop_rate_hz"] = round(hz, 1)
    metrics["param_storm_loop_rate_hz_before"] = round(quiet_hz, 1)
    assert n_ok == SETS // 2 and n_refused == SETS // 2, (n_ok, n_refused)
    assert hz >= min(900.0, 0.9 * quiet_hz), (
        f"controller state at {hz:.0f} Hz during the storm, {quiet_hz:.0f} Hz just before")
    assert safe == 0, f"{safe} SAFE samples during the storm"
