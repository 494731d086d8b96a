#!/usr/bin/env python3
"""Projects data-parallel training of the paper preset to N nodes (issue #21; bench/RESULTS.md "MPI").

A node is a machine like the one measured (2 cores, one rank with 2 threads). The model:

  step(N, b) = compute(b) + allreduce(N)          (ipress does not overlap the two)
  compute(b) = measured seconds of one training step at b samples per rank on one node,
               linear between the measured batch sizes (a fixed part plus a per-sample part)
  allreduce(N) = 2 (N - 1) / N * bytes / (link * efficiency) + 2 (N - 1) * latency
               (a ring allreduce: each node sends and receives 2 (N-1)/N of the gradient)

strong scaling: global batch B (--batch, 64), b = B / N per node; speed-up = step(1, B) / step(N, B / N)
                (N > B is not possible: every rank takes at least one sample of each batch)
weak scaling:   B per node (global B N);             efficiency = compute(B) / step(N, B)

Usage: bench/mpi_projection.py BYTES B1:S1 B2:S2 ... [--efficiency 0.8] [--latency-us 50]
  BYTES: gradient bytes per step (train-policy prints them under mpirun); Bk:Sk: seconds per step
  at batch Bk on one node.
"""
import argparse


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("bytes", type=float)
    ap.add_argument("points", nargs="+")
    ap.add_argument("--efficiency", type=float, default=0.8)
    ap.add_argument("--latency-us", type=float, default=50.0)
    ap.add_argument("--name", default="train-policy, paper preset")
    ap.add_argument("--batch", type=float, default=64)
    a = ap.parse_args()
    pts = sorted((float(b), float(s)) for b, s in (p.split(":") for p in a.points))

    def compute(b):
        if b <= pts[0][0]:
            return pts[0][1] * (b / pts[0][0]) if len(pts) == 1 else pts[0][1] + (b - pts[0][0]) * (pts[1][1] - pts[0][1]) / (pts[1][0] - pts[0][0])
        for (b0, s0), (b1, s1) in zip(pts, pts[1:]):
            if b <= b1:
                return s0 + (b - b0) * (s1 - s0) / (b1 - b0)
        (b0, s0), (b1, s1) = pts[-2], pts[-1]
        return s1 + (b - b1) * (s1 - s0) / (b1 - b0)

    def allreduce(n, gbps):
        if n == 1:
            return 0.0
        return 2 * (n - 1) / n * a.bytes / (gbps * 1e9 / 8 * a.efficiency) + 2 * (n - 1) * a.latency_us * 1e-6

    print(f"{a.name}: {a.bytes / 1e6:.1f} MB of gradients per step; link efficiency {a.efficiency:.0%}, "
          f"latency {a.latency_us:.0f} us; compute(b) from " + ", ".join(f"b={b:g}: {s:.2f} s" for b, s in pts))
    print()
    print("| nodes | link | strong: batch/node | strong: s/step | strong: speed-up | strong: efficiency "
          "| weak: s/step | weak: efficiency | allreduce s (weak) |")
    print("|---|---|---|---|---|---|---|---|---|")
    base = compute(a.batch)
    for gbps in (10, 100):
        for n in (1, 4, 8, 16):
            b = a.batch / n
            weak = base + allreduce(n, gbps)
            if b >= 1:
                strong = compute(b) + allreduce(n, gbps)
                cells = f"{b:g} | {strong:.2f} | {base / strong:.2f}x | {base / strong / n:.0%}"
            else:
                cells = "- | - | - | -"
            print(f"| {n} | {gbps} Gb/s | {cells} | {weak:.2f} | {base / weak:.0%} | {allreduce(n, gbps):.3f} |")


if __name__ == "__main__":
    main()
