"""Closed-form fixture weights shared with the C++ golden tests (tests/support/golden.h).

Model fixtures do not store their weights (ResNet-18 alone is 45 MB): both sides generate them.
Element i of tensor `name` is offset + scale * (2u - 1), u = the top 24 bits of splitmix64's output
for (fnv1a64(name) + (i + 1) * golden_ratio) divided by 2^24. With power-of-two scales (pow2) the
float32 values are bit-identical in Python and C++.
"""
import math

import numpy as np

_MASK = (1 << 64) - 1


def fnv1a64(text):
    h = 0xCBF29CE484222325
    for b in text.encode("utf-8"):
        h = ((h ^ b) * 0x100000001B3) & _MASK
    return h


def closed_form(name, shape, scale, offset=0.0):
    n = int(np.prod(shape)) if len(shape) else 1
    i = np.arange(n, dtype=np.uint64)
    with np.errstate(over="ignore"):
        z = np.uint64(fnv1a64(name)) + (i + np.uint64(1)) * np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    u = (z >> np.uint64(40)).astype(np.float64) * 2.0 ** -24
    return (offset + scale * (2.0 * u - 1.0)).astype(np.float32).reshape(shape)


def pow2(x):
    return 2.0 ** round(math.log2(x))
