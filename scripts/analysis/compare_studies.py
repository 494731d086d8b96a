#!/usr/bin/env python3
"""Do two studies give the same success rates? Strategy by strategy, from their reports.

  compare_studies.py REPORT_A.json REPORT_B.json [--names A B] [--markdown]

REPORT_*.json: `wasserstein-report`'s report.json of two `ipress pipeline --seeds N` runs (say
float32 and --matmul-precision medium, or one detector against a detector per seed). For each
strategy in both (the main rows, not the sweep's conditions):
- the success rate per seed and pooled, with the report's Beta(1, 1) 95 % credible interval;
- whether B's pooled rate lies inside A's interval (the rule of issue #22);
- P(B < A): the probability that B's success probability is below A's, under the two independent
  Beta(1 + successes, 1 + failures) posteriors of the pooled rollouts (numerical integration);
- a 95 % interval of B - A that also carries the spread between seeds: a two-level bootstrap
  resampling each study's seeds, then the rollouts within each drawn seed (20000 replicates,
  fixed generator seed). With three seeds a study's seed-level spread is itself poorly known, so
  this interval is wide; it is the honest one when seeds differ more than their rollouts do.
Numbers only; needs numpy (dev-time tool; ipress itself never needs Python)."""
import argparse
import json
import sys

import numpy as np


def rows(path):
    try:
        with open(path) as f:
            j = json.load(f)
    except (OSError, ValueError) as e:
        sys.exit(f"{path}: cannot read a report ({e})")
    if j.get("format") != "ipress.wasserstein_report":
        sys.exit(f"{path}: not a wasserstein-report report.json")
    out = {}
    for p in j.get("policies", []):
        if p.get("condition", ""):
            continue
        seeds = [(s["successes"], s["episodes"]) for s in p["seeds"]]
        out[p["name"]] = {"seeds": seeds, "successes": p["successes"], "episodes": p["episodes"],
                          "ci": p["success_ci95"]}
    return out


def pct(rate):
    """A seed's rate in whole percent, rounded as report.md rounds it (half away from zero)."""
    return int(np.floor(100 * rate + 0.5))


def pooled(rate):
    """A pooled rate or bound in whole percent, as report.md prints it (printf's %.0f)."""
    return f"{100.0 * rate:.0f}"


def beta_less(sa, na, sb, nb, grid=20001):
    """P(pB < pA) for pA ~ Beta(1+sa, 1+na-sa), pB ~ Beta(1+sb, 1+nb-sb), on a grid."""
    x = np.linspace(0.0, 1.0, grid)
    def pdf(s, n):
        with np.errstate(divide="ignore"):
            lp = s * np.log(x) + (n - s) * np.log1p(-x)
        lp[~np.isfinite(lp)] = -np.inf
        w = np.exp(lp - lp.max())
        return w / np.trapz(w, x)
    fa, fb = pdf(sa, na), pdf(sb, nb)
    cdf_b = np.concatenate([[0.0], np.cumsum((fb[1:] + fb[:-1]) / 2 * np.diff(x))])
    return float(np.trapz(fa * np.minimum(cdf_b, 1.0), x))


def seed_bootstrap(seeds, rng, reps):
    """Pooled success rate of (seeds resampled, then rollouts within each seed), reps times."""
    k = len(seeds)
    rates = np.array([s / n for s, n in seeds])
    sizes = np.array([n for _, n in seeds])
    pick = rng.integers(0, k, size=(reps, k))
    succ = rng.binomial(sizes[pick], rates[pick])
    return succ.sum(axis=1) / sizes[pick].sum(axis=1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--names", nargs=2, default=["A", "B"])
    ap.add_argument("--reps", type=int, default=20000)
    args = ap.parse_args()
    A, B = rows(args.a), rows(args.b)
    na, nb = args.names
    common = [n for n in A if n in B]
    if not common:
        sys.exit(f"{args.a}, {args.b}: no strategy in both reports")
    rng = np.random.default_rng(20261224)
    print(f"| policy | SR per seed, {na} | SR pooled, {na} [95 % CI] | SR per seed, {nb} | "
          f"SR pooled, {nb} [95 % CI] | {nb} inside {na}'s interval | P({nb} < {na}) | "
          f"{nb} - {na}, seed bootstrap [95 %] |")
    print("|---|---|---|---|---|---|---|---|")
    for n in common:
        a, b = A[n], B[n]
        pa, pb = a["successes"] / a["episodes"], b["successes"] / b["episodes"]
        inside = a["ci"][0] <= pb <= a["ci"][1]
        less = beta_less(a["successes"], a["episodes"], b["successes"], b["episodes"])
        d = seed_bootstrap(b["seeds"], rng, args.reps) - seed_bootstrap(a["seeds"], rng, args.reps)
        lo, hi = np.percentile(d, [2.5, 97.5])
        per = lambda r: " / ".join(f"{pct(s / m)}" for s, m in r["seeds"]) + " %"
        ci = lambda r: f"[{pooled(r['ci'][0])}, {pooled(r['ci'][1])}]"
        print(f"| {n} | {per(a)} | {pooled(pa)} % {ci(a)} | {per(b)} | {pooled(pb)} % {ci(b)} | "
              f"{'yes' if inside else 'no'} | {less:.2f} | {100 * (pb - pa):+.0f} [{100 * lo:+.0f}, {100 * hi:+.0f}] pts |")


if __name__ == "__main__":
    main()
