"""The backbone setpoint node as an outside rclpy client sees it: /snake/backbone_setpoint (continuum_msgs) at the
control rate and /snake/backbone_marker (visualization_msgs/Marker) at ~30 Hz, checked against closed forms
written here from the papers (not from our Rust code): the arc (paper 000 Eq 20-21), the truss legs (DESIGN.md),
the tunnel centre line and exterior segment (paper 001 Eq 21-25); exact rates against finite differences of the
published coefficients; tip goals (smooth transition, refusals, NaN dropped); holding on infeasible paths."""

import math
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from visualization_msgs.msg import Marker

from continuum_msgs.msg import BackboneSetpoint
from conftest import launch_system
from harness import all_finite, diag_for, percentile, publication_order, stamp_s, wait_until

T_SETPOINT = "/snake/backbone_setpoint"
T_MARKER = "/snake/backbone_marker"
T_GOAL = "/snake/tip_goal"
NODE = "backbone_setpoints"


def start(node, tmp_path, *params):
    args = ["backbone_setpoints", "--ros-args", "--params-file", "config/snake.yaml"]
    for p in params:
        args += ["-p", p]
    return launch_system(node, tmp_path, "backbone", command=args)


@pytest.fixture
def sut_stop():
    made = []
    yield made.append
    for s in made:
        died = not s.alive()
        code = s.stop()
        if died:
            pytest.fail(f"backbone_setpoints died during the test (exit {code})\n{s.log_tail()}", pytrace=False)


# ---- closed forms written from the papers ------------------------------------------------------------------------


def arc_point(a1, a2, s):
    """x(s) of θ = a1 s, l = a2: a2 ∫0^s (cos a1σ, sin a1σ) dσ."""
    u = a1 * s
    if abs(u) < 1e-6:
        return (a2 * s * (1 - u * u / 6), a2 * s * (u / 2 - u ** 3 / 24))
    return (a2 * math.sin(u) / a1, a2 * (1 - math.cos(u)) / a1)


def truss_legs(fx, fy, ft, w):
    """DESIGN.md: A = x + (w/2)n, B = x − (w/2)n; legs A(i−1)A(i), B(i−1)B(i), B(i−1)A(i)."""
    def ab(i):
        nx, ny = -math.sin(ft[i]), math.cos(ft[i])
        return ((fx[i] + w / 2 * nx, fy[i] + w / 2 * ny), (fx[i] - w / 2 * nx, fy[i] - w / 2 * ny))

    legs = []
    for i in range(1, len(fx)):
        (a0, b0), (a1, b1) = ab(i - 1), ab(i)
        legs += [math.dist(a0, a1), math.dist(b0, b1), math.dist(b0, a1)]
    return legs


def j0(x):
    return sum((-1) ** k * (x / 2) ** (2 * k) / math.factorial(k) ** 2 for k in range(40))


def j0_inverse(y):
    lo, hi = 0.0, 2.404825557695773
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if j0(mid) > y:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def centre_line(h, lengths, curvatures, u):
    """Tunnel centre line at arc length u from the entrance (h, 0), tangent +x: arcs and lines."""
    px, py, psi = h, 0.0, 0.0
    for L, k in zip(lengths, curvatures):
        du = min(u, L)
        if abs(k) < 1e-12:
            px, py = px + du * math.cos(psi), py + du * math.sin(psi)
        else:
            px += (math.sin(psi + k * du) - math.sin(psi)) / k
            py += (math.cos(psi) - math.cos(psi + k * du)) / k
        psi += k * du
        u -= du
        if u <= 0:
            return px, py, psi
    return px + u * math.cos(psi), py + u * math.sin(psi), psi


def exterior_point(h, s1, s, m=4000):
    """x(s) on the exterior: θ = b sin(2πs/s1), b = J0⁻¹(h/s1) (paper 001 Eq 21-22), by Simpson's rule."""
    b = j0_inverse(h / s1)
    f = [(math.cos(b * math.sin(2 * math.pi * (s * j / m) / s1)), math.sin(b * math.sin(2 * math.pi * (s * j / m) / s1)))
         for j in range(m + 1)]
    wts = [1 if j in (0, m) else (4 if j % 2 else 2) for j in range(m + 1)]
    return (s / m / 3 * sum(w * v[0] for w, v in zip(wts, f)), s / m / 3 * sum(w * v[1] for w, v in zip(wts, f)))


def fd_rates(samples, key_v, key_d, k):
    """Central differences of consecutive messages 1 control period apart (by trajectory_time)."""
    errs = []
    for a, b, c in zip(samples, samples[1:], samples[2:]):
        ta, tb, tc = a.trajectory_time, b.trajectory_time, c.trajectory_time
        if not (abs((tc - tb) - 1e-3) < 1e-9 and abs((tb - ta) - 1e-3) < 1e-9) or a.source != c.source:
            continue
        for i in range(k):
            fd = (getattr(c, key_v)[i] - getattr(a, key_v)[i]) / (tc - ta)
            errs.append(abs(fd - getattr(b, key_d)[i]) / (1 + abs(getattr(b, key_d)[i])))
    return errs


def test_setpoint_and_marker_match_the_closed_forms(node, probe, tmp_path, sut_stop, metrics):
    sp = probe(BackboneSetpoint, T_SETPOINT)
    mk = probe(Marker, T_MARKER)
    sut_stop(start(node, tmp_path))
    # the default: an arc following a tip circle (centre (0.75, 0.25), r 0.1, period 1 s, 1 s ramp), 10 modules
    got = sp.wait_count(2500, timeout=30.0)
    msgs = [s.msg for s in got]
    m = msgs[-1]
    assert m.parametrization == BackboneSetpoint.PARAM_ARC and m.parametrization_name == "arc"
    assert m.source == BackboneSetpoint.SOURCE_TIP_PATH and m.source_name == "circle"
    assert m.status == BackboneSetpoint.STATUS_OK and m.status_message == ""
    n, w = m.module_count, m.module_width
    assert n == 10 and w == pytest.approx(0.1)
    worst = {"tip": 0.0, "frames": 0.0, "legs": 0.0, "circle": 0.0}
    for m in msgs[::50]:
        assert len(m.coefficients) == len(m.rates) == len(m.accelerations) == 2
        assert len(m.frame_x) == len(m.frame_y) == len(m.frame_theta) == n + 1 and len(m.leg_lengths) == 3 * n
        assert all_finite([*m.coefficients, *m.rates, *m.accelerations, *m.leg_lengths, *m.tip])
        a1, a2 = m.coefficients
        tx, ty = arc_point(a1, a2, 1.0)
        worst["tip"] = max(worst["tip"], math.dist((tx, ty), m.tip))
        for i in range(n + 1):
            px, py = arc_point(a1, a2, i / n)
            worst["frames"] = max(worst["frames"], math.dist((px, py), (m.frame_x[i], m.frame_y[i])),
                                  abs(m.frame_theta[i] - a1 * i / n))
        legs = truss_legs(m.frame_x, m.frame_y, m.frame_theta, w)
        worst["legs"] = max(worst["legs"], max(abs(x - y) for x, y in zip(legs, m.leg_lengths)))
        if m.trajectory_time > 1.0:  # after the ramp: on the circle
            worst["circle"] = max(worst["circle"], abs(math.dist(m.tip, (0.75, 0.25)) - 0.1))
    assert worst["tip"] < 1e-12 and worst["frames"] < 1e-12 and worst["legs"] < 1e-12, worst
    assert worst["circle"] < 1e-12, worst
    # exact rates: central differences of the published coefficients and tips agree to O(dt²)
    e_rate = fd_rates(msgs, "coefficients", "rates", 2)
    e_acc = fd_rates(msgs, "rates", "accelerations", 2)
    e_tip = fd_rates(msgs, "tip", "tip_velocity", 2)
    assert len(e_rate) > 1000, "too few consecutive messages"
    # (central differences over 1 ms: truncation ≈ dt²·|a‴|/6 ≈ 1e-5 on the 1 s circle; a wrong rate is off by O(1))
    assert max(e_rate) < 1e-4 and max(e_acc) < 1e-3 and max(e_tip) < 1e-4, (max(e_rate), max(e_acc), max(e_tip))
    # rate by stamps
    stamps = [stamp_s(s.msg.header) for s in got]
    periods = [b - a for a, b in zip(stamps, stamps[1:])]
    assert percentile(periods, 50) == pytest.approx(1e-3, rel=0.05)
    # the marker: ~30 Hz line strip through the curve from the base
    marks = mk.wait_count(30, timeout=10.0)
    mm = marks[-1].msg
    assert mm.type == Marker.LINE_STRIP and mm.header.frame_id == "snake_base" and len(mm.points) == 101
    assert math.hypot(mm.points[0].x, mm.points[0].y) < 1e-15
    assert all(all_finite([p.x, p.y, p.z]) for p in mm.points)
    mstamps = [stamp_s(s.msg.header) for s in marks]
    mper = percentile([b - a for a, b in zip(mstamps, mstamps[1:])], 50)
    assert 1 / mper == pytest.approx(30.3, rel=0.1)
    metrics["backbone_setpoint_rate_hz"] = round(1 / percentile(periods, 50), 1)
    metrics["backbone_marker_rate_hz"] = round(1 / mper, 1)
    metrics["backbone_fd_rate_error_max"] = f"{max(e_rate):.1e} (ȧ), {max(e_acc):.1e} (ä)"
    metrics["backbone_closed_form_error_max"] = f"{max(worst.values()):.1e}"


def test_tip_goal_smooth_transition_refusals_and_dropped_input(node, probe, tmp_path, sut_stop, metrics):
    sp = probe(BackboneSetpoint, T_SETPOINT)
    diag = probe(DiagnosticArray, "/diagnostics")
    sut_stop(start(node, tmp_path))
    pub = node.create_publisher(PointStamped, T_GOAL, 10)
    wait_until(lambda: pub.get_subscription_count() > 0, 20.0, "the node subscribes to /snake/tip_goal")
    sp.wait_for(lambda m: m.trajectory_time > 1.5, timeout=20.0, what="the circle is at full speed")

    def goal(x, y, z=0.0):
        g = PointStamped()
        g.header.frame_id = "snake_base"
        g.point.x, g.point.y, g.point.z = x, y, z
        pub.publish(g)

    # unreachable for the arc (on the negative x axis: a1 = ±2π, infinite length): refused, circle goes on
    goal(-0.5, 0.0)
    sp.wait_for(lambda m: m.goals_rejected == 1, timeout=5.0, what="goal refused")
    assert sp.last().msg.source_name == "circle"
    # NaN: dropped and counted by the subscription
    goal(float("nan"), 0.2)
    wait_until(lambda: any((d := diag_for(s.msg, NODE)) and int(d["inputs_dropped"]) >= 1 for s in diag.samples()),
               10.0, "inputs_dropped >= 1 in /diagnostics")
    # a reachable goal: quintic from the moving tip to rest at the goal
    seq = sp.seq
    goal(0.6, 0.25)
    sp.wait_for(lambda m: m.source_name == "static" and m.goals_accepted == 1, timeout=15.0, what="goal reached",
                after=seq)
    got, _ = publication_order(sp.samples(after=seq - 50))
    msgs = [s.msg for s in got]
    switch = next(i for i, m in enumerate(msgs) if m.source_name == "goal")
    assert switch > 0, "no message before the switch"
    # continuity at the switch and during the transition: velocity changes by a·dt per period, never jumps. The
    # Python reader sees only some of the 1000 setpoints per second, so a pair is judged per published period
    # between them (the writer's sequence numbers; stamps when the rmw gives none): |Δv| / periods
    def periods(a, b):
        if a.pub_seq is not None and b.pub_seq is not None:
            return b.pub_seq - a.pub_seq
        return max(1, round((stamp_s(b.msg.header) - stamp_s(a.msg.header)) / 1e-3))

    steps = [math.dist(a.msg.tip_velocity, b.msg.tip_velocity) / periods(a, b) for a, b in zip(got, got[1:])
             if abs(b.msg.trajectory_time - a.msg.trajectory_time - 1e-3) < 1e-9
             or (a.msg.source_name, b.msg.source_name) == ("circle", "goal")]
    speed_before = math.hypot(*msgs[switch - 1].tip_velocity)
    assert speed_before > 0.4, f"the circle should be moving at r·ω = 0.63 m/s, got {speed_before}"
    assert max(steps) < 0.02, f"tip velocity jumped by {max(steps)} m/s in one period"
    last = msgs[-1]
    assert math.dist(last.tip, (0.6, 0.25)) < 1e-12 and math.hypot(*last.tip_velocity) == 0.0
    a1, a2 = last.coefficients
    assert math.dist(arc_point(a1, a2, 1.0), (0.6, 0.25)) < 1e-12
    metrics["backbone_goal_max_velocity_step_per_period"] = f"{max(steps):.2e} m/s (tip speed at the switch {speed_before:.3f} m/s)"


def test_tunnel_manoeuvre_keeps_the_entrance_and_the_centre_line(node, probe, tmp_path, sut_stop):
    sp = probe(BackboneSetpoint, T_SETPOINT)
    sut_stop(start(node, tmp_path, "parametrization:=tunnel", "source:=tunnel", "modules:=20"))
    got = sp.wait_count(3000, timeout=30.0)
    msgs = [s.msg for s in got]
    m = msgs[-1]
    assert m.parametrization == BackboneSetpoint.PARAM_TUNNEL and m.source_name == "tunnel"
    h, L, K = m.tunnel_h, list(m.tunnel_segment_lengths), list(m.tunnel_segment_curvatures)
    assert h == pytest.approx(0.4) and L == pytest.approx([0.2] * 3) and K == pytest.approx([-math.pi / 0.2, math.pi / 0.2, -math.pi / 0.2])
    n = m.module_count
    checked_in = checked_out = 0
    for m in msgs[::300]:
        s1 = m.coefficients[0]
        assert 0.4 < s1 <= 1.0
        for i in range(n + 1):
            s = i / n
            if s > s1 + 1e-9:
                cx, cy, psi = centre_line(h, L, K, s - s1)
                assert math.dist((cx, cy), (m.frame_x[i], m.frame_y[i])) < 1e-9, (s1, s)
                assert abs(psi - m.frame_theta[i]) < 1e-9
                checked_in += 1
            elif i % 5 == 0:
                ex = exterior_point(h, s1, s)
                assert math.dist(ex, (m.frame_x[i], m.frame_y[i])) < 1e-9, (s1, s, ex)
                checked_out += 1
    assert checked_in > 10 and checked_out > 10
    e = fd_rates(msgs, "coefficients", "rates", 1)
    assert len(e) > 1000 and max(e) < 1e-5, max(e)
    assert any(abs(x.rates[0]) > 0.01 for x in msgs), "s1 should be moving in the first 3 s of the schedule"


def test_infeasible_path_holds_the_last_feasible_setpoint(node, probe, tmp_path, sut_stop):
    sp = probe(BackboneSetpoint, T_SETPOINT)
    diag = probe(DiagnosticArray, "/diagnostics")
    # the inextensible Bessel backbone reaches |x| <= 1: this line leaves the reachable set half-way
    sut_stop(start(node, tmp_path, "parametrization:=bessel", "source:=line", "line_from:=[0.7, 0.1]",
                   "line_to:=[1.3, 0.1]", "line_duration:=1.0"))
    held = sp.wait_for(lambda m: m.status == BackboneSetpoint.STATUS_HOLDING, timeout=20.0, what="holding")
    time.sleep(0.5)
    later = sp.last().msg
    assert later.status == BackboneSetpoint.STATUS_HOLDING and later.holding_count > held.msg.holding_count
    assert later.status_message, "the reason is reported"
    assert list(later.coefficients) == list(held.msg.coefficients)
    assert list(later.rates) == [0.0, 0.0] and list(later.accelerations) == [0.0, 0.0]
    assert all_finite([*later.coefficients, *later.tip, *later.leg_lengths]) and math.hypot(*later.tip) <= 1.0
    def warned():
        return any((d := diag_for(s.msg, NODE)) and d["__level__"] in (1, b"\x01") and "holding" in d["__message__"]
                   for s in diag.samples())

    wait_until(warned, 10.0, "diagnostics WARN 'holding ...' while holding")
