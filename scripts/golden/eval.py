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
  study.<case>.expert             the expert's peak forces (m,)
  study.<case>.s<k>.success       strategy k: (S_k, n) 0/1 per seed and rollout
  study.<case>.s<k>.peak          strategy k: (S_k, n) peak forces (NaN where unsuccessful)
  study.<case>.params             (replicates, paired, level)
  study.<case>.draws              the flat index stream of eval/study.h's documented draw order
                                  (numpy.random.Generator.integers), consumed in that order
  study.<case>.w1                 (K, B) each replicate's W1 (scipy), NaN where undefined
  study.<case>.interval           (K, 2) numpy.quantile of the defined replicates at (1 -+ level)/2
  study.<case>.undefined          (K,) replicates without a successful rollout
  study.<case>.prob_lower         (K, K) P(W1_a < W1_b), undefined = larger than any, ties 1/2
  study.<case>.big_interval       (K, 2) the same interval from numpy's own draws at 20 000
                                  replicates (the C++ test compares its own generator's to it)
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


def _study_bootstrap(strategies, expert, paired, replicates, level, rng, record=True):
    """eval/study.h's joint bootstrap, written from its documented definition."""
    stream = []
    K = len(strategies)
    w = np.full((K, replicates), np.nan)
    m = len(expert)
    for r in range(replicates):
        e_idx = rng.integers(0, m, m)
        if record:
            stream.extend(e_idx)
        seeds = []
        for succ, _ in strategies:
            si = rng.integers(0, succ.shape[0], succ.shape[0])
            if record:
                stream.extend(si)
            seeds.append(si)
        if paired:
            n = strategies[0][0].shape[1]
            poses = rng.integers(0, n, n)
            if record:
                stream.extend(poses)
        for k, (succ, peak) in enumerate(strategies):
            pooled = []
            for slot in seeds[k]:
                n = succ.shape[1]
                idx = poses if paired else rng.integers(0, n, n)
                if not paired and record:
                    stream.extend(idx)
                pooled.extend(peak[slot, p] for p in idx if succ[slot, p])
            if pooled:
                w[k, r] = scipy.stats.wasserstein_distance(pooled, expert[e_idx])
    interval = np.full((K, 2), np.nan)
    undefined = np.zeros(K)
    for k in range(K):
        d = w[k][~np.isnan(w[k])]
        undefined[k] = replicates - len(d)
        if len(d):
            interval[k] = np.quantile(d, [(1 - level) / 2, (1 + level) / 2])
    prob = np.full((K, K), 0.5)
    for a in range(K):
        for b in range(K):
            if a == b:
                continue
            x, y = w[a], w[b]
            wins = np.where(np.isnan(x) & np.isnan(y), 0.5,
                            np.where(np.isnan(x), 0.0,
                                     np.where(np.isnan(y), 1.0, (x < y) + 0.5 * (x == y))))
            prob[a, b] = wins.mean()
    return np.array(stream, dtype=np.float64), w, interval, undefined, prob


def _study_strategy(rng, seeds, n, rates, centre, spread):
    succ = np.zeros((seeds, n))
    peak = np.full((seeds, n), np.nan)
    for s in range(seeds):
        succ[s] = rng.uniform(size=n) < rates[s]
        peak[s, succ[s] > 0] = np.maximum(0.3, rng.normal(centre, spread, int(succ[s].sum())))
    return succ, peak


def _study_cases(rng):
    expert = rng.gamma(9.0, 0.37, 30)  # ~3.3 N, as the quick preset's demonstrations
    cases = {
        # paired: three strategies of three / three / two seeds on the same 12 start poses; the last
        # has a seed without a success and one with two (undefined replicates occur)
        "paired": (True, [_study_strategy(rng, 3, 12, [0.9, 0.8, 0.9], 3.6, 0.8),
                          _study_strategy(rng, 3, 12, [0.5, 0.6, 0.4], 6.0, 2.0),
                          _study_strategy(rng, 2, 12, [0.0, 0.17], 9.0, 3.0)]),
        # unpaired: different rollout counts per strategy
        "unpaired": (False, [_study_strategy(rng, 2, 9, [0.7, 0.9], 4.0, 1.0),
                             _study_strategy(rng, 3, 7, [0.6, 0.3, 0.8], 5.0, 1.5)]),
    }
    out = {}
    for name, (paired, strategies) in cases.items():
        p = f"study.{name}."
        replicates, level = 200, 0.95
        stream, w, interval, undefined, prob = _study_bootstrap(strategies, expert, paired, replicates, level,
                                                                np.random.default_rng(7 + len(name)))
        out[p + "expert"] = expert
        for k, (succ, peak) in enumerate(strategies):
            out[p + f"s{k}.success"] = succ
            out[p + f"s{k}.peak"] = peak
        out[p + "params"] = np.array([replicates, 1.0 if paired else 0.0, level])
        out[p + "draws"] = stream
        out[p + "w1"] = w
        out[p + "interval"] = interval
        out[p + "undefined"] = undefined
        out[p + "prob_lower"] = prob
        _, _, big, _, _ = _study_bootstrap(strategies, expert, paired, 20000, level, np.random.default_rng(11),
                                           record=False)
        out[p + "big_interval"] = big
    return out


def generate(out_dir):
    rng = np.random.default_rng(20261212)
    tensors = {}
    tensors.update(_w_cases(rng))
    tensors.update(_beta_cases())
    tensors.update(_quantile_cases(rng))
    tensors.update(_study_cases(rng))
    tensors = {k: np.ascontiguousarray(v, dtype=np.float64) for k, v in tensors.items()}
    st.save(out_dir / "eval_metrics.safetensors", tensors,
            {"writer": "scripts/golden/eval.py", "scipy": scipy.__version__, "numpy": np.__version__})
    print(f"  eval: {len(tensors)} tensors -> eval_metrics.safetensors")
