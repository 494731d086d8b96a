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


# ---- ops and layers -------------------------------------------------------------------------
# Each case stores its inputs/parameters under "<case>.<name>", the output as "<case>.y", a random
# upstream gradient "<case>.gy" and the gradients of sum(y * gy) as "<case>.grad.<name>".

def _vjp(store, case, fn, tensors):
    """Runs fn(**tensors), stores inputs, output, a random upstream gradient and input grads."""
    leaves = {k: v.detach().clone().requires_grad_(v.dtype == torch.float32) for k, v in tensors.items()}
    y = fn(**leaves)
    gy = torch.randn(y.shape)
    if y.requires_grad:
        (y * gy).sum().backward()
    for k, v in leaves.items():
        store[f"{case}.{k}"] = v.detach()
        if v.grad is not None:
            store[f"{case}.grad.{k}"] = v.grad
    store[f"{case}.y"] = y.detach()
    store[f"{case}.gy"] = gy


def _ints(store, key, values):
    store[key] = np.array(values, dtype=np.int64)


def _conv(out_dir):
    torch.manual_seed(1)
    s = {}
    # conv2d: (N,Cin,H,W) = (2,3,7,6), Cout 4; (kernel, stride, padding, dilation)
    for case, (k, st_, pad, dil) in {
        "conv2d_plain": ((3, 3), (1, 1), (0, 0), (1, 1)),
        "conv2d_strided": ((3, 2), (2, 1), (1, 2), (1, 1)),
        "conv2d_dilated": ((3, 3), (2, 2), (2, 2), (2, 2)),
        "conv2d_pointwise": ((1, 1), (1, 1), (0, 0), (1, 1)),
    }.items():
        _vjp(s, case, lambda x, weight, bias: F.conv2d(x, weight, bias, st_, pad, dil),
             {"x": torch.randn(2, 3, 7, 6), "weight": torch.randn(4, 3, *k) * 0.3, "bias": torch.randn(4)})
        _ints(s, f"{case}.config", [*k, *st_, *pad, *dil])
    # conv1d: (2,3,11), Cout 4; (kernel, stride, padding, dilation)
    for case, (k, st_, pad, dil) in {
        "conv1d_plain": (3, 1, 0, 1), "conv1d_same": (5, 1, 2, 1),
        "conv1d_strided": (3, 2, 1, 1), "conv1d_dilated": (3, 1, 2, 2),
    }.items():
        _vjp(s, case, lambda x, weight, bias: F.conv1d(x, weight, bias, st_, pad, dil),
             {"x": torch.randn(2, 3, 11), "weight": torch.randn(4, 3, k) * 0.3, "bias": torch.randn(4)})
        _ints(s, f"{case}.config", [k, st_, pad, dil])
    # conv_transpose1d: (2,3,6), Cout 4, weight (Cin,Cout,K); (kernel, stride, padding, output_padding, dilation)
    for case, (k, st_, pad, opad, dil) in {
        "convt1d_plain": (3, 1, 0, 0, 1), "convt1d_upsample": (4, 2, 1, 0, 1),
        "convt1d_outpad": (3, 2, 1, 1, 1), "convt1d_dilated": (3, 2, 0, 0, 2),
    }.items():
        _vjp(s, case, lambda x, weight, bias: F.conv_transpose1d(x, weight, bias, st_, pad, opad, 1, dil),
             {"x": torch.randn(2, 3, 6), "weight": torch.randn(3, 4, k) * 0.3, "bias": torch.randn(4)})
        _ints(s, f"{case}.config", [k, st_, pad, opad, dil])
    # linear: x (3,5) -> 4
    _vjp(s, "linear", lambda x, weight, bias: F.linear(x, weight, bias),
         {"x": torch.randn(2, 3, 5), "weight": torch.randn(4, 5), "bias": torch.randn(4)})
    st.save(out_dir / "core_conv.safetensors", s, {"torch": torch.__version__})


def _norms(out_dir):
    torch.manual_seed(2)
    s = {}
    # BatchNorm2d(3): one training step from non-default running stats, then eval on new input.
    bn = torch.nn.BatchNorm2d(3)
    with torch.no_grad():
        bn.weight.copy_(torch.randn(3))
        bn.bias.copy_(torch.randn(3))
        bn.running_mean.copy_(torch.randn(3) * 0.1)
        bn.running_var.copy_(torch.rand(3) + 0.5)
    s["bn.running_mean_before"] = bn.running_mean.clone()
    s["bn.running_var_before"] = bn.running_var.clone()
    bn.train()

    def bn_train(x, weight, bias):
        return F.batch_norm(x, bn.running_mean, bn.running_var, weight, bias, True, 0.1, 1e-5)

    _vjp(s, "bn", bn_train, {"x": torch.randn(4, 3, 5, 5) * 2 + 1, "weight": bn.weight.detach(),
                             "bias": bn.bias.detach()})
    s["bn.running_mean_after"] = bn.running_mean.clone()
    s["bn.running_var_after"] = bn.running_var.clone()
    bn.eval()
    x_eval = torch.randn(2, 3, 5, 5)
    s["bn.x_eval"] = x_eval
    s["bn.y_eval"] = bn(x_eval).detach()
    # group_norm: (2,6,4,5), 3 groups
    _vjp(s, "gn", lambda x, weight, bias: F.group_norm(x, 3, weight, bias, 1e-5),
         {"x": torch.randn(2, 6, 4, 5) * 3 - 1, "weight": torch.randn(6), "bias": torch.randn(6)})
    # layer_norm over the last dim: (2,5,8)
    _vjp(s, "ln", lambda x, weight, bias: F.layer_norm(x, (8,), weight, bias, 1e-5),
         {"x": torch.randn(2, 5, 8) * 2 + 0.5, "weight": torch.randn(8), "bias": torch.randn(8)})
    st.save(out_dir / "core_norm.safetensors", s, {"torch": torch.__version__})


def _attention(out_dir):
    torch.manual_seed(3)
    s = {}

    def sdpa(q, k, v):  # explicit: torch 1.13 has no F.scaled_dot_product_attention
        return torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(q.shape[-1]), dim=-1) @ v

    _vjp(s, "sdpa", sdpa, {"q": torch.randn(2, 3, 5, 4), "k": torch.randn(2, 3, 7, 4),
                           "v": torch.randn(2, 3, 7, 6)})
    # nn.MultiheadAttention(8, 2, batch_first=True): self-attention and cross-attention.
    mha = torch.nn.MultiheadAttention(8, 2, batch_first=True)
    names = ["in_proj_weight", "in_proj_bias", "out_proj.weight", "out_proj.bias"]
    params = {n: p.detach().clone() for n, p in mha.named_parameters()}
    assert sorted(params) == sorted(names), sorted(params)

    def run(query, key, value, **p):
        out, _ = torch.nn.utils.stateless.functional_call(
            mha, {n: p[n.replace(".", "_")] for n in names}, (query, key, value), {"need_weights": False})
        return out

    flat = {n.replace(".", "_"): params[n] for n in names}
    x = torch.randn(2, 5, 8)
    _vjp(s, "mha_self", lambda x, **p: run(x, x, x, **p), {"x": x, **flat})
    _vjp(s, "mha_cross", lambda q, kv, **p: run(q, kv, kv, **p),
         {"q": torch.randn(2, 5, 8), "kv": torch.randn(2, 7, 8), **flat})
    # spatial softmax (robomimic): softmax over H*W, expected x (width) and y (height) in [-1,1].
    def spatial_softmax(x):
        n, c, h, w = x.shape
        pos_x, pos_y = np.meshgrid(np.linspace(-1.0, 1.0, w), np.linspace(-1.0, 1.0, h))
        pos_x = torch.from_numpy(pos_x.reshape(h * w)).float()
        pos_y = torch.from_numpy(pos_y.reshape(h * w)).float()
        att = torch.softmax(x.reshape(n * c, h * w), dim=-1)
        return torch.stack([(att * pos_x).sum(-1), (att * pos_y).sum(-1)], dim=-1).reshape(n, c, 2)

    _vjp(s, "spatial_softmax", spatial_softmax, {"x": torch.randn(2, 3, 4, 5) * 2})
    st.save(out_dir / "core_attention.safetensors", s, {"torch": torch.__version__})


def _pointwise_and_losses(out_dir):
    torch.manual_seed(4)
    s = {}
    x = torch.cat([torch.linspace(-8, 8, 33), torch.randn(16) * 3, torch.tensor([-25.0, 25.0, 0.0])])
    for name, fn in {"gelu": F.gelu, "mish": F.mish, "silu": F.silu, "relu": F.relu,
                     "sigmoid": torch.sigmoid, "tanh": torch.tanh}.items():
        _vjp(s, name, lambda x: fn(x), {"x": x})
    _vjp(s, "mse", lambda pred, target: F.mse_loss(pred, target.detach()),
         {"pred": torch.randn(3, 4), "target": torch.randn(3, 4)})
    targets = torch.tensor([0, 3, 1, 1, 2], dtype=torch.int64)
    s["ce.targets"] = targets
    _vjp(s, "ce", lambda logits: F.cross_entropy(logits, targets), {"logits": torch.randn(5, 4) * 2})
    _vjp(s, "ce_weighted", lambda logits, w: F.cross_entropy(logits, targets, weight=w.detach()),
         {"logits": torch.randn(5, 4) * 2, "w": torch.rand(4) + 0.5})
    _vjp(s, "bce", lambda logits, target: F.binary_cross_entropy_with_logits(logits, target.detach()),
         {"logits": torch.randn(3, 4) * 3, "target": torch.rand(3, 4)})
    _vjp(s, "bce_pos", lambda logits, target, pw: F.binary_cross_entropy_with_logits(logits, target.detach(), pos_weight=pw.detach()),
         {"logits": torch.randn(3, 4) * 3, "target": (torch.rand(3, 4) > 0.5).float(), "pw": torch.rand(4) * 3})
    st.save(out_dir / "core_pointwise.safetensors", s, {"torch": torch.__version__})


# ---- optimisers -----------------------------------------------------------------------------
# A 20-step trajectory on a small MLP: Sequential(Linear(4,8), Tanh, Linear(8,3)) with MSE on a
# fixed batch. Stores the initial parameters (state_dict names), and for every step k = 1..20 the
# loss before the step, the gradients used and the parameters after the step.

OPTIM_CASES = {
    "adam_default": ("adam", dict(lr=1e-2)),
    "adam_wd": ("adam", dict(lr=1e-2, betas=(0.95, 0.999), weight_decay=0.1)),
    "adamw_default": ("adamw", dict(lr=1e-2)),
    "adamw_wd": ("adamw", dict(lr=1e-2, betas=(0.95, 0.999), weight_decay=0.1, eps=1e-6)),
}


def _optim(out_dir):
    torch.manual_seed(5)
    s = {}
    x = torch.randn(6, 4)
    target = torch.randn(6, 3)
    s["x"] = x
    s["target"] = target
    init = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.Tanh(), torch.nn.Linear(8, 3)).state_dict()
    for n, v in init.items():
        s[f"init.{n}"] = v.clone()
    for case, (kind, kwargs) in OPTIM_CASES.items():
        model = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.Tanh(), torch.nn.Linear(8, 3))
        model.load_state_dict(init)
        opt = (torch.optim.Adam if kind == "adam" else torch.optim.AdamW)(model.parameters(), **kwargs)
        cfg = {"lr": kwargs["lr"], "beta1": kwargs.get("betas", (0.9, 0.999))[0],
               "beta2": kwargs.get("betas", (0.9, 0.999))[1], "eps": kwargs.get("eps", 1e-8),
               "weight_decay": kwargs.get("weight_decay", 0.0 if kind == "adam" else 1e-2)}
        s[f"{case}.config"] = np.array([cfg["lr"], cfg["beta1"], cfg["beta2"], cfg["eps"],
                                        cfg["weight_decay"]], dtype=np.float64)
        for step in range(1, 21):
            opt.zero_grad()
            loss = F.mse_loss(model(x), target)
            loss.backward()
            s[f"{case}.step{step}.loss"] = loss.detach().reshape(1)
            for n, p in model.named_parameters():
                s[f"{case}.step{step}.grad.{n}"] = p.grad.clone()
            opt.step()
            for n, p in model.named_parameters():
                s[f"{case}.step{step}.param.{n}"] = p.detach().clone()
    st.save(out_dir / "core_optim.safetensors", s, {"torch": torch.__version__})


def generate(out_dir):
    out_dir = pathlib.Path(out_dir)
    _safetensors_interop(out_dir)
    _conv(out_dir)
    _norms(out_dir)
    _attention(out_dir)
    _pointwise_and_losses(out_dir)
    _optim(out_dir)
