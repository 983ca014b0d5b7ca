"""The spatial snake (`continuum launch spatial`) as an outside rclpy client sees it: /spatial/backbone_setpoint
(continuum_msgs/SpatialSetpoint) at the control rate, checked against the helix written here from its definition
(constant body twist ((1 + e) e1, w): g(s) = exp(s xi^), Rodrigues closed form) and the 6-6 Stewart legs of DESIGN.md,
not from our Rust code; the frames as geometry_msgs poses; the RViz markers of the backbone, the plate centres and the
legs and plates; the loop in control (ACTIVE, 6n commands, mm tracking); tip goals in 3-D."""

import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker

from continuum_msgs.msg import SpatialModuleWrenches, SpatialSetpoint
from conftest import launch_system
from harness import all_finite, diag_for, percentile, stamp_s, wait_until

NODE = "spatial_setpoints"


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def matvec(m, v):
    return tuple(sum(m[i][j] * v[j] for j in range(3)) for i in range(3))


def helix_frame(a, s):
    """g(s) = exp(s xi^) for xi = (v, w) = ((1 + e) e1, w): R = I + A W + B W^2, x = (I + B W + C W^2) s v."""
    w = (a[0], a[1], a[2])
    v = (1.0 + a[3], 0.0, 0.0)
    th = s * math.sqrt(sum(x * x for x in w))
    if th < 1e-4:
        A, B, C = 1 - th * th / 6, 0.5 - th * th / 24, 1 / 6 - th * th / 120
    else:
        A, B, C = math.sin(th) / th, (1 - math.cos(th)) / th ** 2, (th - math.sin(th)) / th ** 3
    W = ((0.0, -s * w[2], s * w[1]), (s * w[2], 0.0, -s * w[0]), (-s * w[1], s * w[0], 0.0))
    W2 = tuple(tuple(sum(W[i][k] * W[k][j] for k in range(3)) for j in range(3)) for i in range(3))
    eye = ((1, 0, 0), (0, 1, 0), (0, 0, 1))
    R = tuple(tuple(eye[i][j] + A * W[i][j] + B * W2[i][j] for j in range(3)) for i in range(3))
    M = tuple(tuple(eye[i][j] + B * W[i][j] + C * W2[i][j] for j in range(3)) for i in range(3))
    x = matvec(M, tuple(s * c for c in v))
    return R, x


def quat_matrix(q):
    x, y, z, w = q.x, q.y, q.z, q.w
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
            (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
            (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)))


def stewart_legs(frames, rb, rt, bb, bt):
    """DESIGN.md / model::dynamics::spatial: legs 2j, 2j+1 of a module have base angle 120°·j ∓ bb, top angle
    120°·j ∓ (60° − bt); joints x + R (0, r cos, r sin); leg length |t − b|."""
    legs = []
    for (R0, x0), (R1, x1) in zip(frames, frames[1:]):
        for k in range(6):
            c = (k // 2) * 2 * math.pi / 3
            sg = -1 if k % 2 == 0 else 1
            phi, psi = c + sg * bb, c + sg * (math.pi / 3 - bt)
            b = [x0[i] + v for i, v in enumerate(matvec(R0, (0.0, rb * math.cos(phi), rb * math.sin(phi))))]
            t = [x1[i] + v for i, v in enumerate(matvec(R1, (0.0, rt * math.cos(psi), rt * math.sin(psi))))]
            legs.append(math.dist(b, t))
    return legs


@pytest.fixture
def spatial(node, tmp_path):
    sut = launch_system(node, tmp_path, "spatial")
    yield sut
    died = not sut.alive()
    code = sut.stop()
    if died:
        pytest.fail(f"continuum launch spatial died during the test (exit {code})\n{sut.log_tail()}", pytrace=False)


def test_spatial_setpoint_markers_and_loop(node, probe, spatial, metrics):
    # rclpy deserializes a SpatialSetpoint (21 geometry_msgs/Pose) in ~1.2 ms: a Python subscriber sees a few hundred
    # of the 1000 per second, so each 1 kHz topic is probed alone, and rates are judged by publication sequence
    sp = probe(SpatialSetpoint, "/spatial/backbone_setpoint", keep=2000)
    # the ramp of the circle (1 s) and some of it at full speed
    first = sp.wait_for(lambda x: x.trajectory_time > 1.1, timeout=30.0, what="past the ramp")
    got = [x for x in sp.samples(after=max(first.seq - 150, 0)) if x.seq <= first.seq]
    got += sp.wait_count(300, timeout=30.0, after=first.seq)
    sp.destroy()
    msgs = [s.msg for s in got]
    m = msgs[-1]
    assert m.parametrization == SpatialSetpoint.PARAM_HELIX and m.parametrization_name == "helix"
    assert m.source == SpatialSetpoint.SOURCE_TIP_PATH and m.source_name == "circle"
    assert m.status == SpatialSetpoint.STATUS_OK and m.status_message == ""
    n = m.module_count
    assert n == 20
    geo = (m.base_radius, m.top_radius, m.base_half_angle, m.top_half_angle)
    worst = {"tip": 0.0, "frames": 0.0, "orientation": 0.0, "legs": 0.0, "circle": 0.0, "plane": 0.0,
             "speed": 0.0, "normal_v": 0.0, "centripetal": 0.0}
    w_circle = 2 * math.pi / 2.0  # config/spatial.yaml: r 0.25 m about (0.9, 0, 0) in the plane x = 0.9, period 2 s
    for m in msgs[::5]:
        assert len(m.coefficients) == len(m.rates) == len(m.accelerations) == 4
        assert len(m.frames) == n + 1 and len(m.leg_lengths) == 6 * n
        assert all_finite([*m.coefficients, *m.rates, *m.accelerations, *m.leg_lengths, *m.tip])
        a = list(m.coefficients)
        assert a[0] == 0.0  # torsion fixed at the configured 0
        frames = [helix_frame(a, i / n) for i in range(n + 1)]
        worst["tip"] = max(worst["tip"], math.dist(helix_frame(a, 1.0)[1], m.tip))
        for (R, x), f in zip(frames, m.frames):
            p = f.position
            worst["frames"] = max(worst["frames"], math.dist(x, (p.x, p.y, p.z)))
            Q = quat_matrix(f.orientation)
            worst["orientation"] = max(worst["orientation"], max(abs(Q[i][j] - R[i][j]) for i in range(3) for j in range(3)))
        legs = stewart_legs(frames, *geo)
        worst["legs"] = max(worst["legs"], max(abs(x - y) for x, y in zip(legs, m.leg_lengths)))
        if m.trajectory_time > 1.0:  # after the ramp: uniform motion on the circle
            r = (0.0, m.tip[1], m.tip[2])
            v, acc = m.tip_velocity, m.tip_acceleration
            worst["circle"] = max(worst["circle"], abs(math.hypot(m.tip[1], m.tip[2]) - 0.25))
            worst["plane"] = max(worst["plane"], abs(m.tip[0] - 0.9), abs(v[0]), abs(acc[0]))
            worst["speed"] = max(worst["speed"], abs(math.hypot(*v) - w_circle * 0.25))
            worst["normal_v"] = max(worst["normal_v"], abs(sum(x * y for x, y in zip(r, v))))
            worst["centripetal"] = max(worst["centripetal"],
                                       max(abs(acc[i] + w_circle ** 2 * r[i]) for i in range(3)))
    assert max(worst.values()) < 1e-9, worst
    assert sum(1 for m in msgs if m.trajectory_time > 1.0) > 50, "too few samples after the ramp"
    # 1 kHz by the writer's sequence numbers (the Python side drops most of them)
    if all(s.pub_seq is not None for s in got):
        span = stamp_s(got[-1].msg.header) - stamp_s(got[0].msg.header)
        assert span / (got[-1].pub_seq - got[0].pub_seq) == pytest.approx(1e-3, rel=0.05)
    # markers: ~30 Hz, frame spatial_base, finite, the sizes of 20 modules
    want = {"/spatial/backbone_marker": (Marker.LINE_STRIP, 101), "/spatial/shape_marker": (Marker.LINE_STRIP, n + 1),
            "/spatial/legs_marker": (Marker.LINE_LIST, 2 * 6 * n + 12 * (n + 1))}
    last = {}
    for t, (kind, count) in want.items():
        pr = probe(Marker, t, keep=100)
        mm = pr.wait_count(10, timeout=10.0)[-1].msg
        pr.destroy()
        assert mm.header.frame_id == "spatial_base", t
        assert all(all_finite([p.x, p.y, p.z]) for p in mm.points), t
        assert (mm.type, len(mm.points)) == (kind, count), (t, mm.type, len(mm.points))
        last[t] = mm
    bm = last["/spatial/backbone_marker"]
    assert math.dist((bm.points[0].x, bm.points[0].y, bm.points[0].z), (0, 0, 0)) < 1e-15
    # the last plate centre of the hardware is near the setpoint tip (the tip moves at 0.79 m/s, the marker is of
    # another instant; a 20-module cantilever amplifies sub-mm leg errors ~200x at the tip): a check of the marker,
    # not of the tracking — that is the leg-length RMS below and the lock-step tests
    sh = last["/spatial/shape_marker"]
    assert math.hypot(sh.points[-1].y, sh.points[-1].z) == pytest.approx(0.25, abs=0.1)
    assert sh.points[-1].x == pytest.approx(0.9, abs=0.1)
    # the loop: ACTIVE, 120 commands, leg errors of a few mm at most
    mw = probe(SpatialModuleWrenches, "/spatial/module_wrenches", keep=2000)
    recent = [s.msg for s in mw.wait_count(300, timeout=30.0)]
    mw.destroy()
    active = [x for x in recent if x.mode == SpatialModuleWrenches.MODE_ACTIVE]
    assert len(active) == len(recent), {x.mode_name for x in recent}
    w = active[-1]
    assert len(w.force) == len(w.moment) == n and len(w.leg_forces) == 6 * n and w.feedforward
    cmd = probe(JointState, "/spatial/actuator_commands", keep=100)
    c = cmd.wait_count(20, timeout=10.0)[-1].msg
    cmd.destroy()
    assert len(c.name) == len(c.effort) == 6 * n and c.name[0] == "leg_1" and c.name[-1] == "leg_120"
    assert all_finite(list(c.effort))
    rms = math.sqrt(sum(x.length_error_rms ** 2 for x in active) / len(active))
    assert rms < 5e-3, rms
    # the base cut carries the weight: F_z of cut 0 ≈ 20 plates × 0.05 kg × 9.81 (plus the dynamic part)
    fz0 = [x.force[0].z for x in active]
    assert 9.81 * 0.8 < percentile(fz0, 50) < 9.81 * 1.2, percentile(fz0, 50)
    metrics["spatial_setpoint_closed_form_error_max"] = f"{max(worst.values()):.1e}"
    metrics["spatial_leg_error_rms_m"] = f"{rms:.2e}"
    metrics["spatial_compute_time_us_p50"] = round(percentile([x.compute_time_us for x in active], 50), 1)


def test_spatial_tip_goal(node, probe, spatial):
    """Tip goals in 3-D, judged by what the node reports at 1 Hz (/diagnostics: goals_accepted, goals_rejected,
    source, holding_count), not by a Python reader keeping up with 1 kHz of 21-Pose messages; one setpoint
    sample afterwards checks the tip is exactly the goal and at rest."""
    sp = probe(SpatialSetpoint, "/spatial/backbone_setpoint", keep=200)
    diag = probe(DiagnosticArray, "/diagnostics", keep=200)
    pub = node.create_publisher(PointStamped, "/spatial/tip_goal", 10)
    wait_until(lambda: pub.get_subscription_count() > 0, 20.0, "the node subscribes to /spatial/tip_goal")

    def reported(pred, what, timeout=30.0):
        s = diag.wait_for(lambda m: (d := diag_for(m, NODE)) is not None and pred(d), timeout=timeout, what=what)
        return diag_for(s.msg, NODE)

    reported(lambda d: d.get("source") == "circle", "the circle runs")

    def goal(x, y, z):
        g = PointStamped()
        g.header.frame_id = "spatial_base"
        g.point.x, g.point.y, g.point.z = x, y, z
        pub.publish(g)

    goal(3.0, 0.0, 0.0)  # needs a stretch of 2: beyond stretch_max 0.3, refused
    d = reported(lambda d: int(d["goals_rejected"]) == 1, "goal refused")
    assert d["source"] == "circle" and int(d["goals_accepted"]) == 0, d
    # reachable, taken from wherever the tip is on its circle (0.79 m/s): the transition is planned to stay inside
    # the stroke all the way (it used to hold mid-way for about half of the start phases)
    goal(0.85, 0.1, 0.3)
    d = reported(lambda d: int(d["goals_accepted"]) == 1 and d["source"] == "static", "arrived at the goal")
    assert int(d["holding_count"]) == 0 and int(d["goals_rejected"]) == 1, d
    end = sp.wait_for(lambda m: m.source_name == "static", timeout=10.0, after=sp.seq, what="a setpoint at the goal").msg
    assert math.dist(tuple(end.tip), (0.85, 0.1, 0.3)) < 1e-9
    assert max(abs(v) for v in end.tip_velocity) == 0.0
    assert end.status == SpatialSetpoint.STATUS_OK and end.holding_count == 0
