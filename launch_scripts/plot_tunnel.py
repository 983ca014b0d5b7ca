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
    target = os.environ.get("CARGO_TARGET_DIR", os.path.normpath(os.path.join(here, "..", "target")))
    default_json = os.path.join(target, "plots", "tunnel.json")
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("json", nargs="?", default=default_json, help="figure data (default: %(default)s)")
    ap.add_argument("-o", "--output", default=None, help="PNG path (default: beside the JSON, .png)")
    ap.add_argument("--paper-axes", action="store_true", help="draw our x upwards and y to the right (paper's axes)")
    ap.add_argument("--wall", type=float, default=0.03, help="half-width of the drawn tunnel band (illustrative)")
    ap.add_argument("--dpi", type=float, default=100, help="PNG resolution (default: %(default)s)")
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

    fig, ax = plt.subplots(figsize=(8, 6))
    centre = fig_data["centre_line"]
    h = fig_data["h"]
    centre_len = sum(math.dist(p, q) for p, q in zip(centre, centre[1:]))
    # tunnel band: offset the centre line by ±wall along its normal
    for k, sign in enumerate((1.0, -1.0)):
        wall = []
        for i, p in enumerate(centre):
            q = centre[min(i + 1, len(centre) - 1)]
            r = centre[max(i - 1, 0)]
            tx, ty = q[0] - r[0], q[1] - r[1]
            norm = math.hypot(tx, ty) or 1.0
            wall.append([p[0] - sign * args.wall * ty / norm, p[1] + sign * args.wall * tx / norm])
        ax.plot(*xy(wall), color="0.6", lw=1.0, label=f"tunnel wall (drawn ±{args.wall:g})" if k == 0 else None)
    ax.plot(*xy(centre), color="0.5", lw=0.8, ls="--", label="tunnel centre line", zorder=1)
    cmap = plt.get_cmap("viridis")
    curves = fig_data["curves"]
    n = len(curves)
    for k, c in enumerate(curves):
        color = cmap(k / max(n - 1, 1))
        # Inside the tunnel every backbone lies on the same centre line; draw the longer interiors first so each
        # colour shows from the previous tip dot to its own.
        ax.plot(*xy(c["points"]), color=color, lw=2.0, zorder=3 + (n - k),
                label=f"s1 = {c['s1']:.2f}  (a = {c['a']:.2f})" + ("  tip at entrance" if c["s1"] >= 0.999 else ""))
        ax.plot(*xy([c["points"][-1]]), "o", color=color, mec="k", mew=0.5, ms=5, zorder=20)
    ax.plot([], [], "o", color="w", mec="k", mew=0.5, ms=5, label="tip s = 1 of each backbone")
    ax.plot(*xy([[h, 0.0]]), "k^", ms=8, zorder=21, label=f"tunnel entrance (h = {h:g}, 0)")
    ax.plot(*xy([[0.0, 0.0]]), "ks", ms=7, zorder=21, label="base (0, 0)")
    ax.set_aspect("equal")
    ax.grid(True, lw=0.3)
    unit = "[backbone lengths]"
    if args.paper_axes:
        ax.set_xlabel(f"y (paper x1) {unit}")
        ax.set_ylabel(f"x (paper x2, base axis) {unit}")
    else:
        ax.set_xlabel(f"x (base → tunnel entrance axis) {unit}")
        ax.set_ylabel(f"y {unit}")
    ax.set_title(
        "Slithering into a tunnel — paper 001 §4, Fig. 4\n"
        f"unit-length backbone, entrance h = {h:g}, tunnel centre line {centre_len:.2f} long",
        fontsize=11,
    )
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0,
              title="exterior length s1 (Eq 21 amplitude a)", title_fontsize=8)
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    fig.savefig(out, dpi=args.dpi, bbox_inches="tight")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
