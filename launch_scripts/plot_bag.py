#!/usr/bin/env python3
"""PNG plots of a recorded run: a rosbag2 bag (MCAP or sqlite3 storage) of `continuum launch all --record DIR`.

    python3 launch_scripts/plot_bag.py BAG --out DIR [--compare BAG2] [--dpi 100]

The bag is read with the `rosbags` library; message types are decoded from the definitions embedded in the bag
(no ROS install, no code of ours: a bag without embedded definitions is refused). Every figure whose topics are
missing from the bag is skipped with a note; the script fails only if it can draw none. Writes into DIR:

  shoulder_angles.png    /shoulder/controller_state: desired and estimated angles x, y, z against time.
  shoulder_ct_vs_pd.png  the tracking-error norm |e| against time, one colour per controller mode, and the RMS of
                         |e| per mode. Computed torque vs PD needs both modes: either one run with a mode switch
                         (`ros2 param set /shoulder_controller mode pd` while recording) or two runs, the second
                         given by --compare BAG2 (e.g. recorded with `-p mode:=pd`). Each mode's RMS skips the
                         first 0.5 s after every entry into it (the controller's recovery blend). If only one mode
                         was recorded the figure says so: it is not a comparison then.
  rod_step.png           /rod/controller_state: tip angle θ(L) and setpoint θd, and the error (paper 003 Fig. 9).
  rod_tension.png        cable tension F and the motor torque τm (paper 003 Fig. 10).
  snake_backbone.png     /snake/backbone_setpoint: module frames (the backbone) at 8 instants, base at the origin.
  snake_leg_forces.png   /snake/actuator_commands: every leg's commanded force over time (image: leg × time), and
                         module 1's three legs; /snake/module_wrenches: leg-length tracking RMS.
  timing_period.png      loop period per node: histogram of the differences of consecutive header stamps of the
                         node's 1 kHz topic (fake hardware: actuator_states; controllers: their state/command).
  timing_compute.png     compute time per node: per cycle where a message carries it (/snake/module_wrenches
                         compute_time_us); for every node, the per-second p50 and p99 of `compute_*_us` from
                         /diagnostics (each report covers its last second), as histograms.

Large topics are decimated for the time plots (at most --max-points messages decoded per topic); the period
histograms use every message (the header stamp is read from the CDR bytes directly, without decoding).

Needs: matplotlib, numpy, rosbags (launch_scripts/requirements-ros.txt; `source launch_scripts/ros_env.sh`).
"""
import argparse
import math
import struct
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402

# Node → its periodic topic (header stamped once per control period).
PERIODIC = [
    ("shoulder_hardware", "/shoulder/actuator_states"),
    ("shoulder_controller", "/shoulder/controller_state"),
    ("backbone_setpoints", "/snake/backbone_setpoint"),
    ("snake_hardware", "/snake/actuator_states"),
    ("continuum_torques", "/snake/module_wrenches"),
    ("rod_hardware", "/rod/actuator_states"),
    ("boundary_damper", "/rod/controller_state"),
]
MODE_COLORS = {"computed_torque": "tab:blue", "pd": "tab:orange", "safe": "tab:red", "disabled": "0.5"}
RECOVERY_SKIP = 0.5


def stamp_of(raw, header_first):
    """Header stamp (s) read from the CDR bytes: encapsulation (4 bytes), then int32 sec, uint32 nanosec."""
    if not header_first or len(raw) < 12:
        return None
    end = "<" if raw[1] == 1 else ">"
    sec, nsec = struct.unpack_from(end + "iI", raw, 4)
    return sec + nsec * 1e-9


class Bag:
    """The messages of one bag, by topic: decoded (decimated) and all header stamps."""

    def __init__(self, path, max_points):
        self.path = Path(path)
        self.msgs = {}  # topic -> list of decoded messages
        self.stamps = {}  # topic -> np.array of header stamps, every message
        self.types = {}
        with AnyReader([self.path]) as reader:
            if not any(c.msgdef.data for c in reader.connections):
                raise SystemExit(f"{path}: the bag has no embedded message definitions")
            steps = {}
            first = {}
            for c in reader.connections:
                self.types[c.topic] = c.msgtype
                n = max(c.msgcount, 1)
                steps[c.topic] = max(1, n // max_points) if c.topic != "/diagnostics" else 1
                fields = reader.typestore.fielddefs[c.msgtype][1]
                first[c.topic] = bool(fields) and fields[0][0] == "header"
            count = {}
            stamps = {}
            for conn, _t, raw in reader.messages():
                topic = conn.topic
                k = count.get(topic, 0)
                count[topic] = k + 1
                s = stamp_of(raw, first[topic])
                if s is not None:
                    stamps.setdefault(topic, []).append(s)
                if k % steps[topic] == 0:
                    self.msgs.setdefault(topic, []).append(reader.deserialize(raw, conn.msgtype))
        self.stamps = {k: np.asarray(v) for k, v in stamps.items()}
        all_stamps = [v.min() for v in self.stamps.values() if len(v)]
        self.t0 = min(all_stamps) if all_stamps else 0.0

    def t(self, msgs):
        return np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in msgs]) - self.t0

    def has(self, topic):
        return bool(self.msgs.get(topic))


def save(fig, out, name, dpi, written):
    p = out / name
    fig.tight_layout()
    fig.savefig(p, dpi=dpi)
    plt.close(fig)
    written.append(p)


# ---------------------------------------------------------------------------------------------------------------
def shoulder_angles(bag, out, dpi, written):
    ms = bag.msgs["/shoulder/controller_state"]
    t = bag.t(ms)
    des = np.array([m.desired_angles for m in ms])
    est = np.array([m.estimated_angles for m in ms])
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(t, des[:, j], color="0.3", ls="--", lw=1.0, label="desired")
        ax.plot(t, est[:, j], color="tab:blue", lw=1.0, label="estimated (FK of the legs)")
        ax.set_ylabel(f"θ{'xyz'[j]} [rad]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title(f"Shoulder: desired vs actual angles ({bag.path.name})")
    axes[-1].set_xlabel("t [s]")
    save(fig, out, "shoulder_angles.png", dpi, written)


def mode_segments(t, modes):
    """[(mode, i0, i1)] runs of equal mode."""
    segs, i0 = [], 0
    for i in range(1, len(modes) + 1):
        if i == len(modes) or modes[i] != modes[i0]:
            segs.append((modes[i0], i0, i))
            i0 = i
    return segs


def shoulder_ct_vs_pd(bags, out, dpi, written):
    fig, ax = plt.subplots(figsize=(8, 4))
    per_mode = {}
    for b, bag in enumerate(bags):
        ms = bag.msgs["/shoulder/controller_state"]
        t = bag.t(ms)
        e = np.array([np.linalg.norm(m.tracking_error) for m in ms])
        modes = [m.mode_name for m in ms]
        for mode, i0, i1 in mode_segments(t, modes):
            c = MODE_COLORS.get(mode, "tab:green")
            ax.plot(t[i0:i1], e[i0:i1], color=c, lw=0.8, ls="-" if b == 0 else ":")
            keep = t[i0:i1] >= t[i0] + RECOVERY_SKIP
            per_mode.setdefault(mode, []).extend(e[i0:i1][keep])
    labels = []
    for mode, es in per_mode.items():
        text = f"{mode}: RMS |e| = {math.sqrt(float(np.mean(np.square(es)))):.2e} rad" if es else (
            f"{mode}: < {RECOVERY_SKIP} s per entry, not rated")
        labels.append(plt.Line2D([], [], color=MODE_COLORS.get(mode, "tab:green"), label=text))
    ax.legend(handles=labels, loc="upper right", fontsize=8)
    compared = {"computed_torque", "pd"} <= set(per_mode)
    src = " vs ".join(b.path.name for b in bags)
    ax.set_title(
        ("Shoulder tracking error, computed torque vs PD" if compared else
         f"Shoulder tracking error (only {', '.join(per_mode)} recorded: no CT-vs-PD comparison)")
        + f"\n{src}" + (" (dotted: second bag)" if len(bags) > 1 else ""),
        fontsize=10,
    )
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|θd − θ| [rad]")
    ax.grid(alpha=0.3, which="both")
    save(fig, out, "shoulder_ct_vs_pd.png", dpi, written)


def rod(bag, out, dpi, written):
    ms = bag.msgs["/rod/controller_state"]
    t = bag.t(ms)
    tip = np.array([m.tip_angle for m in ms])
    sp = np.array([m.setpoint for m in ms])
    err = np.array([m.error for m in ms])
    pred = np.array([m.predicted_tip_angle for m in ms])
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    a1.step(t, sp, where="post", color="0.3", ls="--", lw=1.0, label="setpoint θd")
    a1.plot(t, pred, color="tab:green", lw=0.8, ls=":", label="Eq 26 steady state")
    a1.plot(t, tip, color="tab:blue", lw=1.0, label="tip angle θ(L)")
    a1.set_ylabel("angle [rad]")
    a1.legend(loc="best", fontsize=8)
    a1.set_title(f"Rod: step responses of the boundary damper (cf. paper 003 Fig. 9; {bag.path.name})")
    a2.plot(t, err, color="tab:red", lw=0.8)
    a2.set_ylabel("error [rad]")
    a2.set_xlabel("t [s]")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    save(fig, out, "rod_step.png", dpi, written)

    ten = np.array([m.tension for m in ms])
    tau = np.array([m.motor_torque for m in ms])
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    a1.plot(t, ten, color="tab:orange", lw=0.8)
    a1.set_ylabel("cable tension F [N]")
    a1.set_title(f"Rod: cable tension and motor torque (cf. paper 003 Fig. 10; {bag.path.name})")
    a2.plot(t, tau, color="tab:purple", lw=0.8)
    a2.set_ylabel("τm [N·m]")
    a2.set_xlabel("t [s]")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    save(fig, out, "rod_tension.png", dpi, written)


def snake_backbone(bag, out, dpi, written):
    ms = bag.msgs["/snake/backbone_setpoint"]
    t = bag.t(ms)
    idx = np.unique(np.linspace(0, len(ms) - 1, min(8, len(ms))).astype(int))
    fig, ax = plt.subplots(figsize=(6.5, 6))
    cmap = plt.get_cmap("viridis")
    for k, i in enumerate(idx):
        m = ms[i]
        c = cmap(k / max(len(idx) - 1, 1))
        ax.plot(m.frame_x, m.frame_y, "-o", ms=2.5, lw=1.2, color=c, label=f"t = {t[i]:.1f} s")
        ax.plot(m.tip[0], m.tip[1], "x", color=c, ms=7)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    m0 = ms[0]
    ax.set_title(
        f"Snake backbone setpoints ({m0.parametrization_name}, source {m0.source_name}, "
        f"{m0.module_count} modules)\nmodule frames, x = tip; {bag.path.name}",
        fontsize=10,
    )
    save(fig, out, "snake_backbone.png", dpi, written)


def snake_leg_forces(bag, out, dpi, written):
    ms = bag.msgs["/snake/actuator_commands"]
    t = bag.t(ms)
    f = np.array([m.effort for m in ms if len(m.effort) == len(ms[0].effort)])
    t = t[: len(f)]
    rows = 3 if bag.has("/snake/module_wrenches") else 2
    fig, axes = plt.subplots(rows, 1, figsize=(8, 2.6 * rows), sharex=True)
    im = axes[0].imshow(
        f.T, aspect="auto", origin="lower", extent=[t[0], t[-1], 0.5, f.shape[1] + 0.5], cmap="coolwarm",
        vmin=-np.abs(f).max(), vmax=np.abs(f).max(), interpolation="nearest",
    )
    fig.colorbar(im, ax=axes[0], label="force [N]")
    axes[0].set_ylabel("leg (3i−2..3i: module i)")
    axes[0].set_title(f"Snake: commanded leg forces, /snake/actuator_commands ({bag.path.name})", fontsize=10)
    for j in range(min(3, f.shape[1])):
        axes[1].plot(t, f[:, j], lw=0.8, label=f"leg_{j + 1}")
    axes[1].set_ylabel("module 1 [N]")
    axes[1].legend(fontsize=7, loc="upper right")
    axes[1].grid(alpha=0.3)
    if rows == 3:
        w = bag.msgs["/snake/module_wrenches"]
        axes[2].plot(bag.t(w), [m.length_error_rms for m in w], lw=0.8, color="tab:red")
        axes[2].set_ylabel("leg-length RMS [m]")
        axes[2].set_yscale("log")
        axes[2].grid(alpha=0.3, which="both")
    axes[-1].set_xlabel("t [s]")
    save(fig, out, "snake_leg_forces.png", dpi, written)


def timing(bag, out, dpi, written):
    present = [(n, tp) for n, tp in PERIODIC if len(bag.stamps.get(tp, [])) > 2]
    if not present:
        return False
    cols = 2
    rows = math.ceil(len(present) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(9, 2.3 * rows), squeeze=False)
    for ax, (name, topic) in zip(axes.flat, present):
        d = np.diff(np.sort(bag.stamps[topic])) * 1e3
        p50, p99 = np.percentile(d, [50, 99])
        ax.hist(np.clip(d, 0, 5), bins=100, range=(0, 5), color="tab:blue", log=True)
        ax.set_title(f"{name}: p50 {p50:.3f} ms, p99 {p99:.3f} ms, max {d.max():.2f} ms\n{topic}", fontsize=8)
        ax.set_xlabel("period [ms] (clipped at 5)", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(present):]:
        ax.axis("off")
    fig.suptitle(f"Loop period from header stamps ({bag.path.name})", fontsize=10)
    save(fig, out, "timing_period.png", dpi, written)

    diag = {}
    for m in bag.msgs.get("/diagnostics", []):
        for st in m.status:
            kv = {v.key: v.value for v in st.values}
            try:
                p50, p99 = float(kv["compute_p50_us"]), float(kv["compute_p99_us"])
            except (KeyError, ValueError):
                continue
            diag.setdefault(st.name.rsplit("/", 1)[-1], []).append((p50, p99))
    per_cycle = {}
    if bag.has("/snake/module_wrenches"):
        per_cycle["continuum_torques"] = np.array([m.compute_time_us for m in bag.msgs["/snake/module_wrenches"]])
    names = [n for n, _ in PERIODIC if n in diag or n in per_cycle]
    if not names:
        return True
    rows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(9, 2.3 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names):
        hi = 1.0
        if name in per_cycle:
            pc = per_cycle[name]
            hi = max(hi, np.percentile(pc, 99.9))
            ax.hist(pc, bins=60, range=(0, hi * 1.2), color="tab:green", alpha=0.6, label="per cycle (message)")
        if name in diag:
            v = np.array(diag[name])
            hi = max(hi, v.max())
            ax.hist(v[:, 0], bins=30, range=(0, hi * 1.2), color="tab:blue", alpha=0.7, label="p50 per second")
            ax.hist(v[:, 1], bins=30, range=(0, hi * 1.2), color="tab:red", alpha=0.5, label="p99 per second")
        ax.set_title(name, fontsize=8)
        ax.set_xlabel("compute time [µs]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6)
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    fig.suptitle(f"Compute time per cycle (/diagnostics, module_wrenches; {bag.path.name})", fontsize=10)
    save(fig, out, "timing_compute.png", dpi, written)
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bag", help="rosbag2 bag directory (or .mcap file)")
    ap.add_argument("--out", required=True, help="directory for the PNGs (created)")
    ap.add_argument("--compare", help="a second bag for the CT-vs-PD figure (e.g. recorded with mode pd)")
    ap.add_argument("--dpi", type=float, default=100)
    ap.add_argument("--max-points", type=int, default=4000, help="messages decoded per topic for time plots")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    bag = Bag(a.bag, a.max_points)
    written, skipped = [], []

    def need(topics, what, fn):
        missing = [tp for tp in topics if not bag.has(tp)]
        if missing:
            skipped.append(f"{what}: no {', '.join(missing)} in the bag")
        else:
            fn()

    need(["/shoulder/controller_state"], "shoulder", lambda: shoulder_angles(bag, out, a.dpi, written))
    bags = [bag]
    if a.compare:
        other = Bag(a.compare, a.max_points)
        if other.has("/shoulder/controller_state"):
            bags.append(other)
        else:
            skipped.append(f"--compare {a.compare}: no /shoulder/controller_state")
    need(["/shoulder/controller_state"], "shoulder CT vs PD", lambda: shoulder_ct_vs_pd(bags, out, a.dpi, written))
    need(["/rod/controller_state"], "rod", lambda: rod(bag, out, a.dpi, written))
    need(["/snake/backbone_setpoint"], "snake backbone", lambda: snake_backbone(bag, out, a.dpi, written))
    need(["/snake/actuator_commands"], "snake leg forces", lambda: snake_leg_forces(bag, out, a.dpi, written))
    if not timing(bag, out, a.dpi, written):
        skipped.append("timing: none of the nodes' periodic topics is in the bag")
    for s in skipped:
        print(f"plot_bag: skipped {s}", file=sys.stderr)
    for p in written:
        print(p)
    if not written:
        print("plot_bag: nothing to plot", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
