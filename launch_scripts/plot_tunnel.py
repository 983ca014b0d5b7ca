#!/usr/bin/env python3
"""Plot the tunnel slithering figure (paper 001 §4, Figure 4) from the JSON the Rust test writes.

Produce the data, then the PNG:

    CONTINUUM_WRITE_PLOTS=1 cargo test --release --test backbone_fit_tunnel paper_figure
    python3 launch_scripts/plot_tunnel.py [target/plots/tunnel.json] [-o target/plots/tunnel.png]

JSON (continuum_control::model::backbone::tunnel::TunnelFigure):
    {"h": h, "centre_line": [[x, y], ...], "curves": [{"s1": s1, "a": a, "points": [[x, y], ...]}, ...]}

Frame: ours (DESIGN.md) — base at the origin, base/tunnel axis +x, angles CCW. The paper draws its x2 axis (our x)
upwards; our picture is the paper's mirrored about its diagonal (axes swapped, see tunnel.rs). Pass --paper-axes to
draw x upwards and y to the right, as the paper does.

Needs: Python 3 and matplotlib (Agg backend, no display).
"""
import argparse
import json
import math
import os
import sys


def main() -> int:
    here = os.path.dirname(os.path.abspath(__file__))
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(here, "..", "target"))
    default_json = os.path.join(target, "plots", "tunnel.json")
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("json", nargs="?", default=default_json, help="figure data (default: %(default)s)")
    ap.add_argument("-o", "--output", default=None, help="PNG path (default: beside the JSON, .png)")
    ap.add_argument("--paper-axes", action="store_true", help="draw our x upwards and y to the right (paper's axes)")
    ap.add_argument("--wall", type=float, default=0.03, help="half-width of the drawn tunnel band (illustrative)")
    args = ap.parse_args()

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("plot_tunnel.py needs matplotlib (pip install matplotlib)", file=sys.stderr)
        return 2

    with open(args.json) as f:
        fig_data = json.load(f)
    out = args.output or os.path.splitext(args.json)[0] + ".png"

    def xy(points):
        xs = [p[0] for p in points]
        ys = [p[1] for p in points]
        return (ys, xs) if args.paper_axes else (xs, ys)

    fig, ax = plt.subplots(figsize=(7, 7))
    centre = fig_data["centre_line"]
    # tunnel band: offset the centre line by ±wall along its normal
    for sign in (1.0, -1.0):
        wall = []
        for i, p in enumerate(centre):
            q = centre[min(i + 1, len(centre) - 1)]
            r = centre[max(i - 1, 0)]
            tx, ty = q[0] - r[0], q[1] - r[1]
            norm = math.hypot(tx, ty) or 1.0
            wall.append([p[0] - sign * args.wall * ty / norm, p[1] + sign * args.wall * tx / norm])
        ax.plot(*xy(wall), color="0.6", lw=1.0)
    ax.plot(*xy(centre), color="0.5", lw=0.8, ls="--", label="tunnel centre line")
    h = fig_data["h"]
    ax.plot(*xy([[h, 0.0]]), "k^", ms=8, label=f"entrance (h = {h:g}, 0)")
    ax.plot(*xy([[0.0, 0.0]]), "ks", ms=7, label="base")
    cmap = plt.get_cmap("viridis")
    curves = fig_data["curves"]
    for k, c in enumerate(curves):
        color = cmap(k / max(len(curves) - 1, 1))
        ax.plot(*xy(c["points"]), color=color, lw=2.0, label=f"s1 = {c['s1']:.2f}, a = {c['a']:.2f}")
        tip = c["points"][-1]
        ax.plot(*xy([tip]), "o", color=color, ms=4)
    ax.set_aspect("equal")
    ax.grid(True, lw=0.3)
    if args.paper_axes:
        ax.set_xlabel("y (paper x1)")
        ax.set_ylabel("x (paper x2, base axis)")
    else:
        ax.set_xlabel("x (base/tunnel axis)")
        ax.set_ylabel("y")
    ax.set_title("Tunnel slithering, paper 001 §4 (h = 0.4, L = 0.2)")
    ax.legend(fontsize=8, loc="best")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    fig.savefig(out, dpi=120, bbox_inches="tight")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
