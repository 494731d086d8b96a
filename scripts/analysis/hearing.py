#!/usr/bin/python3
"""What a feature cache (`ipress features`) tells a policy about the press, measured on the demonstrations.

  scripts/analysis/hearing.py FEATURES.h5 DEMOS.h5 [DATASET]

DATASET is the per-step vector to measure: embedding (the AST's pooled cls+dist output, default) or
embedding_patch_max (the maximum over its patch tokens, train-policy --ast-pooling patch-max).

Prints, for the per-step embeddings of FEATURES.h5 (z-scored per dimension over all steps):
- click probe: F1 of a class-balanced logistic regression of obs/button_state, fitted on the
  /mask/train episodes (gradient descent, L2 1e-3), scored on /mask/valid;
- between-episode share: the fraction of the embedding's variance that is between episode means;
- click salience: the median norm of the embedding's jump at the press step (the step the click enters
  the window) over the median norm of its other step-to-step changes, and the mean cosine between
  the episodes' press jumps (1: every press moves the embedding the same way);
- speed and clock read-outs: ridge R^2 (train -> valid) of the arm's speed over the last step and of
  the time since the episode began (steps before the press), two cues a policy could copy instead of
  hearing the click.
Measurement only (bench/RESULTS.md, "Study"); needs Debian's python3-h5py and python3-numpy.
"""
import sys

import h5py
import numpy as np


def episodes(features, demos, mask):
    return [n.decode() if isinstance(n, bytes) else n for n in demos["mask"][mask][:]]


def main(feat_path, demo_path, key="embedding"):
    F, D = h5py.File(feat_path, "r"), h5py.File(demo_path, "r")
    names = {m: episodes(F, D, m) for m in ("train", "valid")}
    emb = {n: F["data"][n][key][:].astype(np.float64) for m in names for n in names[m]}
    every = np.concatenate(list(emb.values()))
    mu, sd = every.mean(0), every.std(0) + 1e-6
    z = {n: (e - mu) / sd for n, e in emb.items()}
    state = {n: D["data"][n]["obs/button_state"][:].astype(np.float64) for n in emb}
    press = {n: int(np.argmax(state[n] > 0)) for n in emb}

    # click probe
    Xt = np.concatenate([z[n] for n in names["train"]]); yt = np.concatenate([state[n] for n in names["train"]])
    Xv = np.concatenate([z[n] for n in names["valid"]]); yv = np.concatenate([state[n] for n in names["valid"]])
    w, b = np.zeros(Xt.shape[1]), 0.0
    sw = np.where(yt > 0, (1 - yt.mean()) / yt.mean(), 1.0); sw /= sw.mean()
    for _ in range(3000):
        p = 1 / (1 + np.exp(-(Xt @ w + b))); g = sw * (p - yt)
        w -= 0.05 * (Xt.T @ g / len(yt) + 1e-3 * w); b -= 0.05 * g.mean()
    def f1(X, y):
        p = (X @ w + b) > 0; tp = (p & (y > 0)).sum(); fp = (p & (y == 0)).sum(); fn = (~p & (y > 0)).sum()
        return 2 * tp / max(1, 2 * tp + fp + fn)

    # between-episode share
    Z = np.concatenate(list(z.values()))
    between = sum(len(e) * ((e.mean(0) - Z.mean(0)) ** 2).sum() for e in z.values()) / len(Z)

    # salience
    jumps, typical = [], []
    for n, e in z.items():
        d = np.diff(e, axis=0); p = press[n]
        jumps.append(d[p - 1]); typical.append(np.median(np.linalg.norm(np.delete(d, p - 1, 0), axis=1)))
    J = np.array(jumps); nj = np.linalg.norm(J, axis=1); U = J / nj[:, None]; k = len(U)
    cos = ((U @ U.T).sum() - k) / (k * k - k)

    # speed and clock
    def ridge_r2(target):
        yt_ = np.concatenate([target(n)[1] for n in names["train"]]); Xt_ = np.concatenate([target(n)[0] for n in names["train"]])
        yv_ = np.concatenate([target(n)[1] for n in names["valid"]]); Xv_ = np.concatenate([target(n)[0] for n in names["valid"]])
        A = Xt_.T @ Xt_ + 1e-2 * len(Xt_) * np.eye(Xt_.shape[1])
        c = np.linalg.solve(A, Xt_.T @ (yt_ - yt_.mean())); pv = Xv_ @ c + yt_.mean()
        return 1 - ((pv - yv_) ** 2).sum() / ((yv_ - yv_.mean()) ** 2).sum()
    def speed(n):
        pos = D["data"][n]["obs/eef_pos"][:]
        return z[n], np.r_[0, np.linalg.norm(np.diff(pos, axis=0), axis=1) * 10]
    def clock(n):
        return z[n][:press[n]], np.arange(press[n]) / 10.0

    print(f"{feat_path} {key}: click probe F1 train {f1(Xt, yt):.3f} valid {f1(Xv, yv):.3f}; "
          f"between-episode share {between / Z.var(0).sum():.2f}; "
          f"click salience {np.median(nj / np.array(typical)):.1f} (press jump {np.median(nj):.2f}, "
          f"other steps {np.median(typical):.2f}), press-jump cosine {cos:.2f}; "
          f"speed R^2 {ridge_r2(speed):.2f}, clock R^2 {ridge_r2(clock):.2f}")


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4):
        sys.exit(__doc__)
    main(*sys.argv[1:])
