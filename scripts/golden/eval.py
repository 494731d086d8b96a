"""Evaluation-statistics fixtures: scipy.stats.wasserstein_distance, scipy.stats.beta.ppf and
numpy.quantile (tests/golden/eval_metrics_test.cpp reads them). Everything is stored as F64.

eval_metrics.safetensors (a few KB)
  w.<case>.u, w.<case>.v          the two samples (unequal sizes, ties, negative values, ...)
  w.<case>.uw, w.<case>.vw        weights, for the weighted cases only
  w.<case>.distance  (1,)         scipy.stats.wasserstein_distance(u, v[, uw, vw])
  beta.successes, beta.trials     (k,) as F64 (small integers, exact)
  beta.lower, beta.upper  (k,)    scipy.stats.beta.ppf(0.025 / 0.975, s + 1, n - s + 1)
  q.<case>.x                      a sample
  q.levels           (L,)         quantile levels
  q.<case>.values    (L,)         numpy.quantile(x, levels) (default method "linear")
"""
import numpy as np
import scipy.stats

from golden import safetensors_io as st


def _w_cases(rng):
    cases = {
        # peak forces of the size the report sees: 40 rollouts vs 200 demos, different shapes
        "forces": (rng.gamma(4.0, 0.9, 23), rng.gamma(6.0, 1.1, 200)),
        "unequal": (rng.normal(0.0, 1.0, 7), rng.normal(0.5, 2.0, 12)),
        # ties inside and across the samples
        "ties": (np.array([1.0, 1.0, 2.0, 2.0, 2.0, 5.0]), np.array([2.0, 2.0, 3.0, 1.0, 5.0, 5.0, 5.0, 0.0, 2.0])),
        "negative": (np.array([-3.5, -1.25, -10.0, 0.5]), rng.uniform(-8.0, 2.0, 9)),
        "single": (np.array([3.41]), np.array([6.98])),
        "one_vs_many": (np.array([-2.0]), rng.normal(1.0, 3.0, 15)),
        "disjoint": (rng.uniform(0.0, 1.0, 5), rng.uniform(10.0, 11.0, 8)),
        "identical_values": (np.array([4.0, 4.0, 4.0]), np.array([4.0, 4.0])),
    }
    out = {}
    for name, (u, v) in cases.items():
        out[f"w.{name}.u"] = u
        out[f"w.{name}.v"] = v
        out[f"w.{name}.distance"] = np.array([scipy.stats.wasserstein_distance(u, v)])
    weighted = {
        "weighted": (rng.normal(0.0, 1.0, 6), rng.normal(1.0, 1.0, 4), rng.uniform(0.1, 3.0, 6),
                     rng.uniform(0.1, 3.0, 4)),
        # a zero weight removes a value; integer weights = repeated values
        "weighted_zero": (np.array([0.0, 1.0, 7.0]), np.array([0.5, 2.0]), np.array([1.0, 2.0, 0.0]),
                          np.array([3.0, 1.0])),
    }
    for name, (u, v, uw, vw) in weighted.items():
        out[f"w.{name}.u"] = u
        out[f"w.{name}.v"] = v
        out[f"w.{name}.uw"] = uw
        out[f"w.{name}.vw"] = vw
        out[f"w.{name}.distance"] = np.array([scipy.stats.wasserstein_distance(u, v, uw, vw)])
    return out


def _beta_cases():
    pairs = [(0, 1), (1, 1), (0, 5), (5, 5), (0, 40), (40, 40), (1, 40), (20, 40), (21, 40), (39, 40),
             (3, 7), (18, 40), (22, 40), (50, 100), (0, 1000), (517, 1000)]
    s = np.array([p[0] for p in pairs], dtype=np.float64)
    n = np.array([p[1] for p in pairs], dtype=np.float64)
    return {
        "beta.successes": s,
        "beta.trials": n,
        "beta.lower": scipy.stats.beta.ppf(0.025, s + 1, n - s + 1),
        "beta.upper": scipy.stats.beta.ppf(0.975, s + 1, n - s + 1),
    }


def _quantile_cases(rng):
    levels = np.array([0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0, 1.0 / 3.0])
    cases = {
        "odd": rng.normal(5.0, 2.0, 9),
        "even": rng.normal(5.0, 2.0, 10),
        "ties": np.array([3.0, 1.0, 3.0, 3.0, 2.0, 2.0]),
        "single": np.array([-1.5]),
        "pair": np.array([1.0, 4.0]),
    }
    out = {"q.levels": levels}
    for name, x in cases.items():
        out[f"q.{name}.x"] = x
        out[f"q.{name}.values"] = np.quantile(x, levels)
    return out


def generate(out_dir):
    rng = np.random.default_rng(20261212)
    tensors = {}
    tensors.update(_w_cases(rng))
    tensors.update(_beta_cases())
    tensors.update(_quantile_cases(rng))
    tensors = {k: np.ascontiguousarray(v, dtype=np.float64) for k, v in tensors.items()}
    st.save(out_dir / "eval_metrics.safetensors", tensors,
            {"writer": "scripts/golden/eval.py", "scipy": scipy.__version__, "numpy": np.__version__})
    print(f"  eval: {len(tensors)} tensors -> eval_metrics.safetensors")
