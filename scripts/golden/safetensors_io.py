"""Minimal safetensors writer/reader (F32/F16/BF16/I64 ...) so fixtures need no extra package.

Format: u64 little-endian header length N, N bytes of JSON
{"__metadata__": {...str: str}, name: {"dtype", "shape", "data_offsets": [begin, end]}},
then the raw little-endian row-major data. The header is space-padded to a multiple of 8.
"""
import json
import struct

import numpy as np

_DTYPES = {
    np.dtype("float32"): "F32",
    np.dtype("float16"): "F16",
    np.dtype("float64"): "F64",
    np.dtype("int64"): "I64",
    np.dtype("int32"): "I32",
    np.dtype("uint8"): "U8",
}


def _to_numpy(value):
    if hasattr(value, "detach"):  # torch tensor
        value = value.detach().cpu()
        if str(value.dtype) == "torch.bfloat16":
            raw = value.view(dtype=__import__("torch").int16).numpy().view(np.uint16)
            return raw, "BF16"
        value = value.numpy()
    value = np.asarray(value)
    # ascontiguousarray alone would turn a 0-d scalar into shape (1,); keep the shape.
    value = np.ascontiguousarray(value).reshape(value.shape)
    return value, _DTYPES[value.dtype]


def save(path, tensors, metadata=None):
    """Writes {name: array or torch tensor} to path, in sorted name order."""
    header = {}
    if metadata:
        header["__metadata__"] = {str(k): str(v) for k, v in metadata.items()}
    blobs = []
    offset = 0
    for name in sorted(tensors):
        array, dtype = _to_numpy(tensors[name])
        data = array.astype(array.dtype.newbyteorder("<"), copy=False).tobytes()
        header[name] = {"dtype": dtype, "shape": list(array.shape),
                        "data_offsets": [offset, offset + len(data)]}
        blobs.append(data)
        offset += len(data)
    text = json.dumps(header, separators=(",", ":")).encode("utf-8")
    text += b" " * ((8 - len(text) % 8) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text)))
        f.write(text)
        for blob in blobs:
            f.write(blob)


def load(path):
    """Reads a safetensors file into ({name: numpy array}, metadata dict)."""
    inverse = {v: k for k, v in _DTYPES.items()}
    with open(path, "rb") as f:
        raw = f.read()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8:8 + n].decode("utf-8"))
    metadata = header.pop("__metadata__", {})
    base = 8 + n
    out = {}
    for name, info in header.items():
        begin, end = info["data_offsets"]
        if info["dtype"] == "BF16":
            bits = np.frombuffer(raw[base + begin:base + end], dtype="<u2").astype(np.uint32) << 16
            array = bits.view(np.float32)
        else:
            array = np.frombuffer(raw[base + begin:base + end], dtype=inverse[info["dtype"]].newbyteorder("<"))
        out[name] = array.reshape(info["shape"])
    return out, metadata
