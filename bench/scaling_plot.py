#!/usr/bin/env python3
"""bench/scaling.sh's TSV as an SVG figure (no plotting library needed): wall time and peak memory
of each stage against its work (demonstrations, or rollouts for evaluate), log-log; in the wall-time
panel a dashed slope-1 line through each stage's first point (linear growth). Dev-time only.

    python3 bench/scaling_plot.py scaling.tsv bench/scaling.svg
"""
import csv
import math
import sys

COLORS = {"collect": "#1f77b4", "finetune-ast": "#d62728", "train-policy": "#2ca02c", "evaluate": "#9467bd"}
W, H, M = 420, 300, 55  # panel size and margin


def panel(x0, rows, key, title, unit, linear_guides):
    """One log-log panel at x offset x0 (linear_guides: the dashed slope-1 lines); returns its SVG
    elements."""
    xs = [r["n"] for r in rows]
    ys = [r[key] for r in rows]
    lx0, lx1 = math.log10(min(xs) / 1.3), math.log10(max(xs) * 1.3)
    ly0, ly1 = math.log10(min(ys) / 1.5), math.log10(max(ys) * 2.5)

    def px(x):
        return x0 + M + (math.log10(x) - lx0) / (lx1 - lx0) * (W - 1.5 * M)

    def py(y):
        return M / 2 + (ly1 - math.log10(y)) / (ly1 - ly0) * (H - 1.5 * M)

    out = [f'<text x="{x0 + W / 2}" y="18" text-anchor="middle" font-size="14">{title}</text>',
           f'<rect x="{x0 + M}" y="{M / 2}" width="{W - 1.5 * M}" height="{H - 1.5 * M}" fill="none" stroke="#444"/>']
    for e in range(math.floor(ly0), math.ceil(ly1) + 1):
        for m in (1, 2, 5):
            v = m * 10 ** e
            if ly0 <= math.log10(v) <= ly1:
                y = py(v)
                out.append(f'<line x1="{x0 + M}" y1="{y:.1f}" x2="{x0 + W - M / 2}" y2="{y:.1f}" stroke="#ddd"/>')
                out.append(f'<text x="{x0 + M - 4}" y="{y + 4:.1f}" text-anchor="end" font-size="10">{v:g}</text>')
    for v in sorted(set(xs)):
        x = px(v)
        out.append(f'<line x1="{x:.1f}" y1="{M / 2}" x2="{x:.1f}" y2="{H - M}" stroke="#eee"/>')
        out.append(f'<text x="{x:.1f}" y="{H - M + 14}" text-anchor="middle" font-size="10">{v:g}</text>')
    out.append(f'<text x="{x0 + W / 2 + M / 4}" y="{H - M + 32}" text-anchor="middle" font-size="11">'
               'demonstrations (evaluate: rollouts)</text>')
    out.append(f'<text x="{x0 + 14}" y="{H / 2}" text-anchor="middle" font-size="11" '
               f'transform="rotate(-90 {x0 + 14} {H / 2})">{unit}</text>')
    for stage, color in COLORS.items():
        pts = sorted((r["n"], r[key]) for r in rows if r["stage"] == stage)
        if not pts:
            continue
        line = " ".join(f"{px(x):.1f},{py(y):.1f}" for x, y in pts)
        out.append(f'<polyline points="{line}" fill="none" stroke="{color}" stroke-width="2"/>')
        for x, y in pts:
            out.append(f'<circle cx="{px(x):.1f}" cy="{py(y):.1f}" r="3" fill="{color}"/>')
        (xa, ya), xb = pts[0], pts[-1][0]
        if linear_guides:
            out.append(f'<line x1="{px(xa):.1f}" y1="{py(ya):.1f}" x2="{px(xb):.1f}" y2="{py(ya * xb / xa):.1f}" '
                       f'stroke="{color}" stroke-dasharray="4 3" stroke-width="1"/>')
    return out


def main():
    if len(sys.argv) != 3:
        sys.exit("usage: scaling_plot.py scaling.tsv out.svg")
    with open(sys.argv[1]) as f:
        rows = [{"stage": r["stage"], "n": float(r["n"]), "wall": float(r["wall_s"]), "rss": float(r["max_rss_mb"])}
                for r in csv.DictReader(f, delimiter="\t")]
    if not rows:
        sys.exit(f"scaling_plot.py: {sys.argv[1]} has no rows")
    parts = panel(0, rows, "wall", "wall time", "seconds", True) + panel(W, rows, "rss", "peak memory (max RSS)", "MB",
                                                                      False)
    legend_y = H + 8
    for i, (stage, color) in enumerate(COLORS.items()):
        x = 70 + i * 180
        parts.append(f'<line x1="{x}" y1="{legend_y}" x2="{x + 24}" y2="{legend_y}" stroke="{color}" stroke-width="2"/>')
        parts.append(f'<text x="{x + 30}" y="{legend_y + 4}" font-size="12">{stage}</text>')
    parts.append(f'<text x="{W}" y="{legend_y + 24}" text-anchor="middle" font-size="11" fill="#555">'
                 'dashed (wall time): linear growth from the first point</text>')
    svg = (f'<svg xmlns="http://www.w3.org/2000/svg" width="{2 * W}" height="{H + 40}" '
           f'font-family="sans-serif">\n<rect width="100%" height="100%" fill="white"/>\n' + "\n".join(parts) + "\n</svg>\n")
    with open(sys.argv[2], "w") as f:
        f.write(svg)


if __name__ == "__main__":
    main()
