#!/usr/bin/python3
"""How peaked the keypoint softmax of a policy's small image encoder is (analysis, dev-time only):

    /usr/bin/python3 bench/keypoint_sharpness.py policy_oracle.safetensors demos.h5 [--episodes 8] [--frames 4]

Re-implements the "small" ConvKeypointEncoder (libipress/src/diffusion/policy.cpp) in numpy, in
evaluation mode (centre crop), with the checkpoint's weights and its config's keypoint_temperature,
(or --temperature), and runs it on a few frames of the approach (the first 60 % of each episode) of the first training
episodes. Prints, over frames and keypoints, the median number of effective positions exp(H) of each
keypoint's softmax over the map (H its entropy; the map size means flat, 1 means one position),
the median top-1 mass and the logits' standard deviation across the map after the temperature.
Needs numpy and h5py (Debian's python3-numpy, python3-h5py).
"""
import argparse
import json
import struct

import h5py
import numpy as np


def read_safetensors(path):
    with open(path, "rb") as f:
        blob = f.read()
    n = struct.unpack("<Q", blob[:8])[0]
    header = json.loads(blob[8:8 + n])
    dtypes = {"F32": np.float32, "I64": np.int64}
    tensors = {}
    for name, v in header.items():
        if name == "__metadata__":
            continue
        begin, end = v["data_offsets"]
        tensors[name] = np.frombuffer(blob[8 + n + begin:8 + n + end], dtype=dtypes[v["dtype"]]).reshape(v["shape"])
    return tensors, header.get("__metadata__", {})


def conv2d(x, w, b, stride, pad):
    n, c, h, wd = x.shape
    _, _, kh, kw = w.shape
    xp = np.pad(x, ((0, 0), (0, 0), (pad, pad), (pad, pad)))
    oh, ow = (h + 2 * pad - kh) // stride + 1, (wd + 2 * pad - kw) // stride + 1
    taps = np.empty((n, c, kh, kw, oh, ow), np.float32)
    for i in range(kh):
        for j in range(kw):
            taps[:, :, i, j] = xp[:, :, i:i + stride * oh:stride, j:j + stride * ow:stride]
    return np.einsum("ncijyx,ocij->noyx", taps, w, optimize=True) + b[None, :, None, None]


def group_norm(x, groups, weight, bias, eps=1e-5):
    n, c, h, w = x.shape
    g = x.reshape(n, groups, -1)
    g = (g - g.mean(-1, keepdims=True)) / np.sqrt(g.var(-1, keepdims=True) + eps)
    return g.reshape(n, c, h, w) * weight[None, :, None, None] + bias[None, :, None, None]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("policy")
    ap.add_argument("demos")
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--frames", type=int, default=4)
    ap.add_argument("--temperature", type=float, default=0,
                    help="override the checkpoint's keypoint_temperature (0: the checkpoint's)")
    a = ap.parse_args()
    w, meta = read_safetensors(a.policy)
    cfg = json.loads(meta["ipress.model_config"])
    if cfg["encoder"] != "small":
        raise SystemExit(f"{a.policy}: encoder {cfg['encoder']}, this script re-implements 'small' only")
    temperature = a.temperature if a.temperature > 0 else cfg.get("keypoint_temperature", 1.0)
    p = lambda k: w["obs_encoder." + k]
    with h5py.File(a.demos, "r") as f:
        names = [s.decode() if isinstance(s, bytes) else s for s in f["mask/train"][:a.episodes]]
        frames = []
        for name in names:
            rgb = f["data"][name]["obs/wrist_rgb"]
            for t in np.linspace(0, 0.6 * rgb.shape[0], a.frames).astype(int):
                frames.append(rgb[t])
    x = np.stack(frames).astype(np.float32) / 255.0
    top = (cfg["image_height"] - cfg["crop_height"]) // 2
    left = (cfg["image_width"] - cfg["crop_width"]) // 2
    x = x[:, top:top + cfg["crop_height"], left:left + cfg["crop_width"], :].transpose(0, 3, 1, 2) * 2 - 1
    h = x
    for i, (stride, pad) in enumerate([(2, 2), (2, 1), (1, 1)], 1):
        h = conv2d(h, p(f"conv{i}.weight"), p(f"conv{i}.bias"), stride, pad)
        h = np.maximum(group_norm(h, 8, p(f"norm{i}.weight"), p(f"norm{i}.bias")), 0)
    logits = conv2d(h, p("keypoints.weight"), p("keypoints.bias"), 1, 0) / temperature
    n, k, mh, mw = logits.shape
    logits = logits.reshape(n, k, -1)
    soft = np.exp(logits - logits.max(-1, keepdims=True))
    soft /= soft.sum(-1, keepdims=True)
    entropy = -(soft * np.log(soft + 1e-30)).sum(-1)
    print(f"{a.policy}: T {temperature:g}, map {mh}x{mw}, {n} frames x {k} keypoints: effective positions "
          f"median {np.median(np.exp(entropy)):.1f} of {mh * mw}, top-1 mass median {np.median(soft.max(-1)):.3f}, "
          f"logit std / T median {np.median(logits.std(-1)):.2f}")


if __name__ == "__main__":
    main()
