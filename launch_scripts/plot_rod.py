#!/usr/bin/env python3
"""Figs. 9-10-like plots (paper 003 §IX) from `continuum rod experiment --out run.json`.

Produce the data, then the PNGs:

    cargo build --release --bin continuum
    target/release/continuum rod experiment --out target/plots/rod.json
    python3 launch_scripts/plot_rod.py target/plots/rod.json [out_prefix] [--dpi 100]

writes out_prefix_fig9.png  (tip angle θ(L) against time with the setpoint staircase θd, both runs) and
       out_prefix_fig10.png (cable tension F against time, both runs);
out_prefix defaults to the JSON path without its extension.

JSON: {"uncoupled": run, "coupled": run}, run = {"gains": {"kp", "kd", "kc", ...}, "steps": [...],
"samples": [{"t", "tip_angle", "theta_d", "tension", "motor_torque"}, ...]} in SI units (s, rad, N, N·m).
Panel (a) is the uncoupled run (kd = kc = 0), panel (b) the coupled one (tension feedback kc, tip damping kd).

A RECORDED run of the real nodes (an rclpy subscriber of /rod/controller_state; the rclpy test
tests/rclpy/test_rod_system.py writes one) is plotted with --recorded:

    python -m pytest tests/rclpy -k "rod and step"      # writes target/plots/rod_recorded.json
    python3 launch_scripts/plot_rod.py --recorded target/plots/rod_recorded.json [out_prefix]

writes out_prefix_fig9.png (tip-angle error θ(L) − θd and the tip angle with its setpoint) and out_prefix_fig10.png
(cable tension F and its flexural part F − EI θ(L)/(L a), Eq 23-25). JSON: {"gains": {...}, "samples": [{"t",
"tip_angle", "theta_d", "tension", "motor_torque", "mode"}, ...]}.

Needs: Python 3 and matplotlib (Agg backend, no display).
"""
import argparse
import json
import math
import sys

RUNS = [("uncoupled", "(a) uncoupled", "tab:blue"), ("coupled", "(b) coupled", "tab:orange")]


def series(run, key):
    return [s[key] for s in run["samples"]]


def gains_text(g):
    return f"kp = {g['kp']:.3g} N·m/rad, kd = {g['kd']:.3g} N·m·s/rad, kc = {g['kc']:.3g} m"


def rms(xs):
    return math.sqrt(sum(x * x for x in xs) / len(xs)) if xs else float("nan")


def step_lines(ax, run):
    for st in run["steps"][1:]:
        ax.axvline(st["t_step"], color="0.75", lw=0.6, ls=":", zorder=0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("json", help="output of `continuum rod experiment --out FILE`")
    ap.add_argument("prefix", nargs="?", default=None, help="PNG path prefix (default: the JSON path without .json)")
    ap.add_argument("--dpi", type=float, default=100, help="PNG resolution (default: %(default)s)")
    ap.add_argument("--recorded", action="store_true", help="the JSON is one recorded run of the real nodes")
    args = ap.parse_args()

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("plot_rod.py needs matplotlib (pip install matplotlib)", file=sys.stderr)
        return 2

    with open(args.json) as f:
        data = json.load(f)
    prefix = args.prefix or args.json.rsplit(".", 1)[0]
    deg = 180.0 / math.pi
    if args.recorded:
        return plot_recorded(plt, data, prefix, args.dpi)

    # Fig. 9: tip angle and setpoint staircase, one panel per run.
    fig, axes = plt.subplots(2, 1, sharex=True, sharey=True, figsize=(8, 6))
    for ax, (name, label, color) in zip(axes, RUNS):
        run = data[name]
        t = series(run, "t")
        ax.plot(t, [v * deg for v in series(run, "theta_d")], color="k", lw=1.0, ls="--", drawstyle="steps-post",
                label="setpoint θd")
        ax.plot(t, [v * deg for v in series(run, "tip_angle")], color=color, lw=0.9, label="tip angle θ(L)")
        step_lines(ax, run)
        ax.set_ylabel("angle [deg]")
        ax.set_title(f"{label}: {gains_text(run['gains'])}", fontsize=9)
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("Tip angle, §IX staircase (4 × 22.5° up, 2 × 45° down) — cf. paper 003 Fig. 9", fontsize=11)
    fig.tight_layout()
    fig.savefig(prefix + "_fig9.png", dpi=args.dpi)
    print(f"wrote {prefix}_fig9.png")

    # Fig. 10: cable tension, one panel per run, same scale.
    fig, axes = plt.subplots(2, 1, sharex=True, sharey=True, figsize=(8, 6))
    for ax, (name, label, color) in zip(axes, RUNS):
        run = data[name]
        t = series(run, "t")
        f = series(run, "tension")
        ax.plot(t, f, color=color, lw=0.6, label=f"cable tension F (RMS {rms(f):.2f} N)")
        ax.axhline(0.0, color="k", lw=0.5)
        step_lines(ax, run)
        ax.set_ylabel("F [N]")
        ax.set_title(f"{label}: {gains_text(run['gains'])}", fontsize=9)
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("t [s]   (dotted: setpoint steps)")
    fig.suptitle("Cable tension, §IX staircase — cf. paper 003 Fig. 10", fontsize=11)
    fig.tight_layout()
    fig.savefig(prefix + "_fig10.png", dpi=args.dpi)
    print(f"wrote {prefix}_fig10.png")
    return 0


# Paper 003 testbed (papers README): EI = 2e11 · 6.05e-13 N·m², L = 0.64 m, cable offset a = 1.27 cm.
EI, LENGTH, A_OFF = 2e11 * 6.05e-13, 0.64, 0.0127


def plot_recorded(plt, run, prefix, dpi) -> int:
    """Figs 9-10 of one recorded run of the real nodes (continuum launch rod, recorded by rclpy)."""
    deg = 180.0 / math.pi
    t = series(run, "t")
    th, thd, f = series(run, "tip_angle"), series(run, "theta_d"), series(run, "tension")
    tau = series(run, "motor_torque")
    title = f"recorded run (real nodes over DDS): {gains_text(run['gains'])}"
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    axes[0].plot(t, [(a - b) * deg for a, b in zip(th, thd)], lw=0.8, color="tab:orange")
    axes[0].axhline(0.0, color="k", lw=0.5)
    axes[0].set_ylabel("θ(L) − θd [deg]")
    axes[0].set_title("cf. paper 003 Fig. 9: endpoint angle error", fontsize=9)
    axes[1].plot(t, [v * deg for v in thd], "k--", lw=1.0, drawstyle="steps-post", label="setpoint θd")
    axes[1].plot(t, [v * deg for v in th], lw=0.8, color="tab:orange", label="tip angle θ(L)")
    axes[1].set_ylabel("angle [deg]")
    axes[1].legend(fontsize=8)
    axes[1].set_xlabel("t [s] (from the step)")
    for ax in axes:
        ax.grid(True, lw=0.3)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(prefix + "_fig9.png", dpi=dpi)
    print(f"wrote {prefix}_fig9.png")
    qs = EI / (LENGTH * A_OFF)
    flex = [a - qs * b for a, b in zip(f, th)]
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
    axes[0].plot(t, f, lw=0.6, color="tab:orange", label="cable tension F")
    axes[0].set_ylabel("F [N]")
    axes[1].plot(t, flex, lw=0.6, color="tab:red", label=f"flexural part F − EIθ(L)/(La) (RMS {rms(flex):.2f} N)")
    axes[1].set_ylabel("F_flex [N]")
    axes[2].plot(t, [v * 1e3 for v in tau], lw=0.6, color="tab:green", label="motor torque τm")
    axes[2].set_ylabel("τm [mN·m]")
    axes[2].set_xlabel("t [s] (from the step)")
    for ax in axes:
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=8, loc="upper right")
    fig.suptitle("cf. paper 003 Fig. 10: " + title, fontsize=9)
    fig.tight_layout()
    fig.savefig(prefix + "_fig10.png", dpi=dpi)
    print(f"wrote {prefix}_fig10.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
