"""Golden fixtures for nn::ResNet18 (tests/golden/nn_resnet_test.cpp), from torchvision 0.14.

The reference is torchvision.models.resnet18 itself (BatchNorm2d), the same with every BatchNorm2d
replaced by GroupNorm(C // 16, C) as Diffusion Policy does, and the heads: classifier (fc, 10
classes), global average pool (fc = Identity) and Diffusion Policy's hybrid encoder (robomimic
SpatialSoftmax: 1x1 conv `pool.nets` 512 -> 32, softmax over H*W, expected (x, y) with
linspace(-1, 1) grids, flatten [x0, y0, ...], `proj` = Linear(64, 64), ReLU).

Weights are NOT stored (resnet18 is 45 MB). Every parameter, buffer, input and output weight comes
from a closed-form generator that tests/golden/nn_resnet_test.cpp implements identically; the
fixture's metadata "spec" maps each tensor name to [scale, offset] and "names" lists the model's
state_dict keys in PyTorch's order:

    seed  = FNV-1a 64 of the tensor name (UTF-8)
    z_i   = splitmix64 finaliser of seed + (i + 1) * 0x9E3779B97F4A7C15   (uint64, wrapping)
    u_i   = (z_i >> 40) * 2^-24                                             (exact, in [0, 1))
    x_i   = float32(offset + scale * (2 u_i - 1))     computed in float64, then rounded once

scale is a power of two, so the values are bit-identical in numpy and C++. num_batches_tracked
stays 0. The reference runs in float64 on those float32 values; stored: the output y, the
gradients of sum(y * gy) at sampled elements (indices stored) of the input x and of some
parameters, and in train mode the updated running statistics of two BatchNorm layers.
"""
import json
import math

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
import torchvision

from golden import safetensors_io as st
from golden.closed_form import closed_form, fnv1a64, pow2  # noqa: F401  (shared with C++)


class SpatialSoftmaxPool(nn.Module):
    """robomimic SpatialSoftmax (temperature 1, no noise) with its 1x1 conv named `nets`."""

    def __init__(self, in_channels, keypoints):
        super().__init__()
        self.nets = nn.Conv2d(in_channels, keypoints, kernel_size=1)

    def forward(self, f):
        x = self.nets(f)
        b, k, h, w = x.shape
        pos_x, pos_y = np.meshgrid(np.linspace(-1.0, 1.0, w), np.linspace(-1.0, 1.0, h))
        pos_x = torch.from_numpy(pos_x.reshape(1, h * w)).to(x.dtype)
        pos_y = torch.from_numpy(pos_y.reshape(1, h * w)).to(x.dtype)
        att = F.softmax(x.reshape(b * k, h * w), dim=-1)
        ex = torch.sum(pos_x * att, dim=1, keepdim=True)
        ey = torch.sum(pos_y * att, dim=1, keepdim=True)
        return torch.cat([ex, ey], 1).view(b, k * 2)


class Model(nn.Module):
    def __init__(self, norm, head):
        super().__init__()
        norm_layer = (lambda c: nn.GroupNorm(c // 16, c)) if norm == "group" else nn.BatchNorm2d
        net = torchvision.models.resnet18(num_classes=10, norm_layer=norm_layer)
        self.head = head
        # Register in torchvision's order so state_dict keys come out as torchvision's.
        for name, child in net.named_children():
            if name in ("avgpool", "fc") and head != "classifier":
                continue
            self.add_module(name, child)
        if head == "spatial_softmax":
            self.pool = SpatialSoftmaxPool(512, 32)
            self.proj = nn.Linear(64, 64)

    def forward(self, x):
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        if self.head == "spatial_softmax":
            return F.relu(self.proj(self.pool(x)))
        x = torch.flatten(F.adaptive_avg_pool2d(x, 1), 1)
        return self.fc(x) if self.head == "classifier" else x


def spec_of(name, shape):
    """[scale, offset] of a state_dict tensor (None: leave as is)."""
    leaf = name.rsplit(".", 1)[-1]
    if leaf == "num_batches_tracked":
        return None
    is_norm = len(shape) == 1 and not name.startswith(("fc.", "proj.", "pool."))
    if is_norm:
        return {"weight": [0.25, 1.0], "bias": [0.125, 0.0], "running_mean": [0.125, 0.0],
                "running_var": [0.5, 1.0]}[leaf]
    if leaf == "bias":
        return [0.0625, 0.0]
    fan_in = int(np.prod(shape[1:]))
    return [pow2(math.sqrt(6.0 / fan_in)), 0.0]


SAMPLED = ["conv1.weight", "bn1.weight", "layer1.0.conv1.weight", "layer2.0.downsample.0.weight",
           "layer3.1.bn2.bias", "layer4.1.conv2.weight"]


def make_case(out, name, norm, head, train, n=2, h=64, w=80):
    torch.manual_seed(0)
    model = Model(norm, head)
    spec = {}
    state = {}
    for key, value in model.state_dict().items():
        s = spec_of(key, tuple(value.shape))
        if s is not None:
            spec[key] = s
            value.copy_(torch.from_numpy(closed_form(key, tuple(value.shape), *s)))
        state[key] = value.clone()
    names = list(model.state_dict().keys())
    spec["x"] = [1.0, 0.0]
    x32 = closed_form("x", (n, 3, h, w), 1.0)
    model = model.double()
    model.train(train)
    x = torch.from_numpy(x32).double().requires_grad_(True)
    y = model(x)
    spec["gy"] = [1.0, 0.0]
    gy = torch.from_numpy(closed_form("gy", tuple(y.shape), 1.0)).double()
    (y * gy).sum().backward()

    tensors = {f"{name}.y": y.detach().float()}
    params = dict(model.named_parameters())
    params["x"] = x
    sampled = ["x"] + SAMPLED + [k for k in ("fc.weight", "fc.bias", "pool.nets.weight", "proj.weight")
                         if k in params]
    rng = np.random.default_rng(fnv1a64(name) & 0xFFFFFFFF)
    for key in sampled:
        g = params[key].grad.detach().reshape(-1)
        idx = np.sort(rng.choice(g.numel(), size=min(256, g.numel()), replace=False)).astype(np.int64)
        tensors[f"{name}.grad.{key}.index"] = idx
        tensors[f"{name}.grad.{key}"] = g[torch.from_numpy(idx)].float()
    if train and norm == "batch":
        buffers = dict(model.named_buffers())
        for key in ("bn1", "layer4.1.bn2", "layer2.0.downsample.1"):
            for b in ("running_mean", "running_var"):
                tensors[f"{name}.{key}.{b}"] = buffers[f"{key}.{b}"].float()
    meta = {"spec": json.dumps(spec), "names": json.dumps(names), "norm": norm, "head": head,
            "train": str(int(train))}
    st.save(out / f"resnet_{name}.safetensors", tensors, metadata=meta)


def generate(out_dir):
    torch.set_num_threads(2)
    make_case(out_dir, "bn_eval_classifier", "batch", "classifier", train=False)
    make_case(out_dir, "bn_train_classifier", "batch", "classifier", train=True)
    make_case(out_dir, "gn_avgpool", "group", "avgpool", train=True)
    make_case(out_dir, "gn_spatial_softmax", "group", "spatial_softmax", train=True)
