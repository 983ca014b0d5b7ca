#!/usr/bin/env python3
"""Figs. 9-10-like plots (paper 003 §IX) from `continuum rod experiment --out run.json`.

Usage: plot_rod.py run.json [out_prefix]   -> out_prefix_fig9.png (tip-angle error, both runs),
                                              out_prefix_fig10.png (tension during the last step).
"""
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def series(run, key):
    return [s[key] for s in run["samples"]]


def main():
    path = sys.argv[1]
    prefix = sys.argv[2] if len(sys.argv) > 2 else path.rsplit(".", 1)[0]
    data = json.load(open(path))
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    for ax, (name, title) in zip(axes, [("uncoupled", "(a) kc = 0, kd = 0"), ("coupled", "(b) with coupling")]):
        run = data[name]
        t = series(run, "t")
        err = [a - d for a, d in zip(series(run, "tip_angle"), series(run, "theta_d"))]
        ax.plot(t, [e * 180 / 3.141592653589793 for e in err], lw=0.8)
        ax.set_ylabel("θ(L) − θd [deg]")
        ax.set_title(title)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(prefix + "_fig9.png", dpi=120)

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, lw in [("uncoupled", 0.6), ("coupled", 1.6)]:
        run = data[name]
        t0 = run["steps"][-1]["t_step"]
        pts = [(s["t"] - t0, s["tension"]) for s in run["samples"] if s["t"] >= t0]
        ax.plot([p[0] for p in pts], [p[1] for p in pts], lw=lw, label=name)
    ax.set_xlabel("t − t_step [s] (last step, 45° → 0°)")
    ax.set_ylabel("F [N]")
    ax.legend()
    fig.tight_layout()
    fig.savefig(prefix + "_fig10.png", dpi=120)


if __name__ == "__main__":
    main()
