#!/usr/bin/env python3
"""Markdown table for the kernels section of bench/RESULTS.md from Google Benchmark JSON files.

Dev-time helper (the toolchain never runs Python). Takes the best (fastest) repetition of each
benchmark over all files given, because on a shared machine interference only ever slows a run
down (the wall-clock and the CPU-time columns each take their own fastest repetition).
Two rates: wall-clock GFLOP/s, and GFLOP per CPU-second of the whole process (the benches
use MeasureProcessCPUTime), i.e. the rate per busy core, which stays meaningful when other jobs
take the cores away. Ratios use the per-core rate: "% Eigen" against BM_eigen_gemm 2048^3 in
the same binary at the same thread count, "% peak" against the nominal AVX-512 FMA peak of
235 GFLOP/s per core.

usage: kernels_table.py run1_bm_conv.json [run2_bm_conv.json ...] > table.md
"""
import collections
import json
import sys

PEAK_PER_CORE = 235.0

best = collections.OrderedDict()   # (binary, name) -> (gflops, gbs, ms, label)
for path in sys.argv[1:]:
    d = json.load(open(path))
    binary = d["context"]["executable"].rsplit("/", 1)[-1]
    for b in d["benchmarks"]:
        if b.get("run_type") == "aggregate":
            continue
        key = (binary, b["run_name"])
        ms = b["real_time"] * {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}[b["time_unit"]]
        cpu_ms = b["cpu_time"] * {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}[b["time_unit"]]
        g = b.get("GFLOPS", 0.0)
        per_core = g * ms / cpu_ms if cpu_ms > 0 else 0.0
        v = (g, b.get("GB/s", 0.0), ms, b.get("label", ""), per_core, cpu_ms)
        if key not in best:
            best[key] = v
        else:  # fastest wall-clock and fastest CPU time are taken separately
            o = best[key]
            w = v if v[2] < o[2] else o
            c = v if v[5] < o[5] else o
            best[key] = (w[0], w[1], w[2], v[3], c[4], c[5])

def threads_of(name):
    parts = name.replace("/real_time", "").split("/")
    if "eigen_gemm" in name or "gemm_ipress" in name or "gemm_split" in name or "linear" in name:
        return int(parts[4])
    if "conv2d_fwd" in name or "conv2d_bwd" in name or "sdpa_fwd/" in name or "sdpa_bwd/" in name:
        return int(parts[2])
    if "resnet18" in name or "fma_peak" in name or "max_pool" in name or "batch_norm" in name:
        return int(parts[1])
    if "layer_norm/" in name or "group_norm/" in name or "softmax_rows" in name:
        return int(parts[2])
    return 1

eigen = {}
for (binary, name), v in best.items():
    if "eigen_gemm/2048/2048/2048" in name:
        eigen[(binary, threads_of(name))] = v[4]

print("| benchmark | label | threads | wall (ms) | CPU (ms) | GFLOP/s wall | GFLOP per core-s | "
      "GB/s wall | % Eigen GEMM (per core) | % FMA peak (per core) |")
print("|---|---|---|---|---|---|---|---|---|---|")
for (binary, name), (g, gb, ms, label, pc, cpu_ms) in best.items():
    t = threads_of(name)
    ref = eigen.get((binary, t))
    pe = f"{100 * pc / ref:.0f} %" if ref and pc else ""
    pp = f"{100 * pc / PEAK_PER_CORE:.0f} %" if pc else ""
    short = name.replace("/real_time", "").replace("/process_time", "").replace("ipress::bench::", "")
    print(f"| {binary}: {short} | {label} | {t} | {ms:.3f} | {cpu_ms:.3f} | {g:.1f} | "
          f"{pc:.1f} | {gb:.1f} | {pe} | {pp} |")
