"""Golden fixtures for the core area: safetensors interop, ops, layers and optimisers.

Every fixture is small (KB). Inputs come from a seeded torch generator; each file stores the
inputs, the parameters, the outputs and the gradients the C++ golden tests compare with.
"""
import math
import pathlib

import numpy as np
import torch
import torch.nn.functional as F

from golden import safetensors_io as st


def _safetensors_interop(out_dir):
    """A file written by the Python writer (read by tests/unit/io_safetensors_test.cpp), and a
    check that the file the C++ writer produced (committed by that test) reads back here."""
    f16 = np.array([0.0, 1.0, -2.0, 0.5, 65504.0, 2.0 ** -14, 2.0 ** -24, -(2.0 ** -20)],
                   dtype=np.float16).reshape(2, 4)
    bf16 = torch.tensor([1.0, -3.5, 1.0e30, math.pi, -0.0, 2.0 ** -130], dtype=torch.bfloat16)
    tensors = {
        "f32": (np.arange(12, dtype=np.float32).reshape(3, 4) * 0.5 - 1.0),
        "f16": f16,
        "f16_as_f32": f16.astype(np.float32),
        "bf16": bf16,
        "bf16_as_f32": bf16.to(torch.float32),
        "i64": np.array([-3, 0, 7, 1 << 40], dtype=np.int64),
        "u8": np.array([0, 255, 7], dtype=np.uint8),
        "empty": np.zeros((0, 3), dtype=np.float32),
        "scalar": np.array(42.0, dtype=np.float32),
    }
    st.save(out_dir / "core_safetensors_python.safetensors", tensors,
            {"writer": "scripts/golden/safetensors_io.py", "note": "ipress fixture"})

    cpp = out_dir / "core_safetensors_cpp.safetensors"
    if not cpp.exists():
        print("  core: core_safetensors_cpp.safetensors not there yet (run io_safetensors_test "
              "with IPRESS_UPDATE_FIXTURES=1); interop check skipped")
        return
    arrays, meta = st.load(cpp)
    # The values io_safetensors_test.cpp writes (cpp_interop_file()): closed forms.
    assert meta == {"model": "{\"layers\":2}", "writer": "ipress"}, meta
    a = arrays["weight"]
    assert a.dtype == np.float32 and a.shape == (2, 3, 5), a.shape
    expected = np.array([(i * 0.25 - 3.0) for i in range(30)], dtype=np.float32).reshape(2, 3, 5)
    assert np.array_equal(a, expected)
    b = arrays["step"]
    assert b.dtype == np.int64 and b.shape == (1,) and int(b[0]) == 1234567890123
    c = arrays["bias"]
    assert c.shape == (4,) and np.array_equal(c, np.array([1.5, -2.0, 0.0, 1e-8], dtype=np.float32))
    print("  core: C++-written safetensors file reads back in the Python reader: ok")


def generate(out_dir):
    out_dir = pathlib.Path(out_dir)
    _safetensors_interop(out_dir)
