"""launch_scripts/plot_bag.py on a rosbag2 MCAP bag written by rosbags' own writer with the real message
definitions (tests/rclpy/bag_util.py): synthetic 1 kHz data of every system with known stamps, a shoulder mode
switch and a rod step. Checks every PNG is written and not blank, that the stamps read straight from the CDR
bytes equal the ones written, and that a second bag (--compare) is accepted."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bag_util import REPO, BagWriter

SCRIPT = REPO / "launch_scripts" / "plot_bag.py"
PNGS = [
    "shoulder_angles.png",
    "shoulder_ct_vs_pd.png",
    "rod_step.png",
    "rod_tension.png",
    "snake_backbone.png",
    "snake_leg_forces.png",
    "timing_period.png",
    "timing_compute.png",
]
T0 = 1_700_000_000.0
DT = 1e-3
N = 4000  # 4 s at 1 kHz
MODULES = 4


def _load_plot_bag():
    spec = importlib.util.spec_from_file_location("plot_bag", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _write_synthetic(path, shoulder_modes=("computed_torque", "pd"), seed=1):
    rng = np.random.default_rng(seed)
    stamps = {}
    with BagWriter(path) as w:
        T = w.ts.types
        f64 = lambda xs: np.asarray(xs, dtype=np.float64)  # noqa: E731

        def header(t):
            sec = int(t)
            return T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9))), frame_id=""
            )

        def put(topic, msgtype, t, msg):
            stamps.setdefault(topic, []).append(t)
            w.write(topic, msgtype, int(t * 1e9), msg)

        for k in range(N):
            tk = k * DT
            # jittered stamps (±50 µs), like a real loop
            t = T0 + tk + rng.uniform(-5e-5, 5e-5)
            mode = shoulder_modes[0] if tk < N * DT / 2 or len(shoulder_modes) == 1 else shoulder_modes[1]
            des = f64([0.2 * np.sin(2 * tk), 0.1 * np.cos(2 * tk), 0.05 * tk])
            err = f64(rng.normal(0, 1e-3 if mode == "computed_torque" else 1e-2, 3))
            put("/shoulder/controller_state", "continuum_msgs/msg/ShoulderControllerState", t,
                T["continuum_msgs/msg/ShoulderControllerState"](
                    header=header(t), desired_angles=des, desired_rates=f64([0, 0, 0]),
                    estimated_angles=des - err, estimated_rates=f64([0, 0, 0]), tracking_error=err,
                    fk_residual=0.0, lvdt_fault=False, commanded_forces=f64([1, 2, 3, 4]),
                    measured_forces=f64([1, 2, 3, 4]), mode=1 if mode == "computed_torque" else 2,
                    mode_name=mode, setpoint_source="internal"))
            put("/shoulder/actuator_states", "sensor_msgs/msg/JointState", t,
                T["sensor_msgs/msg/JointState"](header=header(t), name=["leg1", "leg2", "leg3", "leg4"],
                                                position=f64([0.3] * 4), velocity=f64([0] * 4), effort=f64([1] * 4)))
            sp = 0.0 if tk < 1.0 else 0.5
            tip = sp * (1 - np.exp(-max(tk - 1.0, 0) / 0.1))
            put("/rod/controller_state", "continuum_msgs/msg/RodControllerState", t,
                T["continuum_msgs/msg/RodControllerState"](
                    header=header(t), tip_angle=tip, tip_rate=0.0, setpoint=sp, error=tip - sp,
                    tension=5 * np.exp(-tk) * np.sin(40 * tk), motor_torque=0.1 * (sp - tip), kp=1.0, kd=0.1,
                    kc=0.01, kp_eff=1.0, kd_eff=0.1, jeff=0.01, lyapunov_lumped=0.0,
                    predicted_tip_angle=0.87 * sp, mode=1, mode_name="active", setpoint_source="internal"))
            a1 = 1.0 + 0.5 * np.sin(tk)
            s = np.linspace(0, 1, MODULES + 1)
            fx = np.sin(a1 * s) / a1
            fy = (1 - np.cos(a1 * s)) / a1
            put("/snake/backbone_setpoint", "continuum_msgs/msg/BackboneSetpoint", t,
                T["continuum_msgs/msg/BackboneSetpoint"](
                    header=header(t), parametrization=0, parametrization_name="arc", coefficients=f64([a1, 1.0]),
                    rates=f64([0.5 * np.cos(tk), 0]), accelerations=f64([0, 0]), source=2, source_name="circle",
                    trajectory_time=tk, status=0, status_message="", holding_count=0, goals_accepted=0,
                    goals_rejected=0, tip=f64([fx[-1], fy[-1]]), tip_velocity=f64([0, 0]),
                    tip_acceleration=f64([0, 0]), module_count=MODULES, module_width=0.1, frame_x=f64(fx),
                    frame_y=f64(fy), frame_theta=f64(a1 * s), leg_lengths=f64([0.25] * 3 * MODULES),
                    tunnel_h=0.0, tunnel_segment_lengths=f64([]), tunnel_segment_curvatures=f64([])))
            legs = f64(10 * np.sin(tk + np.arange(3 * MODULES)))
            put("/snake/actuator_commands", "sensor_msgs/msg/JointState", t,
                T["sensor_msgs/msg/JointState"](header=header(t), name=[f"leg_{i + 1}" for i in range(3 * MODULES)],
                                                position=f64([]), velocity=f64([]), effort=legs))
            put("/snake/module_wrenches", "continuum_msgs/msg/ModuleWrenches", t,
                T["continuum_msgs/msg/ModuleWrenches"](
                    header=header(t), mode=1, mode_name="active", module_count=MODULES, force_x=f64([0] * MODULES),
                    force_y=f64([0] * MODULES), moment=f64([0] * MODULES), leg_forces=legs,
                    desired_lengths=f64([0.25] * 3 * MODULES), desired_rates=f64([0] * 3 * MODULES),
                    cut_status=np.zeros(MODULES, dtype=np.uint8), singular_cuts=0, saturated_cuts=0,
                    model="continuum", feedforward=True, length_error_rms=1e-4 * (1 + rng.random()),
                    length_error_max=2e-4, compute_time_us=float(rng.gamma(4, 5))))
            if k % 1000 == 999:
                statuses = []
                for name in ("shoulder_controller", "shoulder_hardware", "continuum_torques", "boundary_damper"):
                    vals = {"rate_hz": "1000.0", "compute_p50_us": f"{rng.uniform(5, 10):.1f}",
                            "compute_p99_us": f"{rng.uniform(20, 40):.1f}", "mode": "active"}
                    statuses.append(T["diagnostic_msgs/msg/DiagnosticStatus"](
                        level=0, name=f"/{name}", message="", hardware_id=name,
                        values=[T["diagnostic_msgs/msg/KeyValue"](key=k2, value=v) for k2, v in vals.items()]))
                put("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", t,
                    T["diagnostic_msgs/msg/DiagnosticArray"](header=header(t), status=statuses))
    return stamps


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    d = tmp_path_factory.mktemp("bags")
    stamps = _write_synthetic(d / "run_ct_pd")
    _write_synthetic(d / "run_pd", shoulder_modes=("pd",), seed=2)
    return d, stamps


def test_plot_bag_writes_every_figure(bags, tmp_path):
    d, _ = bags
    out = tmp_path / "png"
    r = subprocess.run([sys.executable, str(SCRIPT), str(d / "run_ct_pd"), "--out", str(out),
                        "--compare", str(d / "run_pd"), "--max-points", "800"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "skipped" not in r.stderr, r.stderr
    import matplotlib.image as mpimg

    for name in PNGS:
        p = out / name
        assert p.is_file(), f"{name} missing; stdout:\n{r.stdout}\nstderr:\n{r.stderr}"
        assert p.stat().st_size > 15_000, f"{name}: only {p.stat().st_size} bytes"
        img = mpimg.imread(p)[..., :3]
        # Not blank: a real plot has many distinct colours and a spread of intensity.
        assert img.std() > 0.05, f"{name} looks blank (std {img.std():.3f})"
        assert len(np.unique((img * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 50, name


def test_stamps_read_from_cdr_equal_the_written_ones_and_modes_are_split(bags):
    d, stamps = bags
    pb = _load_plot_bag()
    bag = pb.Bag(d / "run_ct_pd", max_points=500)
    for topic, want in stamps.items():
        got = bag.stamps[topic]
        assert len(got) == len(want), topic
        assert np.max(np.abs(got - np.asarray(want))) < 2e-9, topic
    # decimated decoding: at most ~max_points messages per 1 kHz topic, every diagnostics message
    assert 400 <= len(bag.msgs["/shoulder/controller_state"]) <= 1000
    assert len(bag.msgs["/diagnostics"]) == len(stamps["/diagnostics"])
    modes = [m.mode_name for m in bag.msgs["/shoulder/controller_state"]]
    segs = pb.mode_segments(None, modes)
    assert [s[0] for s in segs] == ["computed_torque", "pd"]


def test_a_bag_with_only_one_topic_plots_what_it_can(tmp_path):
    with BagWriter(tmp_path / "rod_only") as w:
        T = w.ts.types
        for k in range(300):
            t = T0 + k * DT
            sec = int(t)
            h = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
                sec=sec, nanosec=int((t - sec) * 1e9)), frame_id="")
            w.write("/rod/controller_state", "continuum_msgs/msg/RodControllerState", int(t * 1e9),
                    T["continuum_msgs/msg/RodControllerState"](
                        header=h, tip_angle=0.001 * k, tip_rate=0.0, setpoint=0.5, error=0.001 * k - 0.5,
                        tension=np.sin(k / 10), motor_torque=0.0, kp=1.0, kd=0.0, kc=0.0, kp_eff=1.0, kd_eff=0.0,
                        jeff=0.0, lyapunov_lumped=0.0, predicted_tip_angle=0.4, mode=1, mode_name="active",
                        setpoint_source="internal"))
    out = tmp_path / "png"
    r = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path / "rod_only"), "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.glob("*.png")) == ["rod_step.png", "rod_tension.png", "timing_period.png"]
    assert "skipped shoulder" in r.stderr and "skipped snake backbone" in r.stderr
