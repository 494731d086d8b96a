"""Shared timing helper of the PyTorch twins in bench/ (dev-time only)."""
import statistics
import time


def timed(fn, warmup, repeats):
    """Runs fn `warmup` times untimed, then `repeats` times; returns the median wall and
    process-CPU (all threads) milliseconds."""
    for _ in range(warmup):
        fn()
    wall, cpu = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        fn()
        wall.append((time.perf_counter() - w) * 1e3)
        cpu.append((time.process_time() - c) * 1e3)
    return statistics.median(wall), statistics.median(cpu)
