"""Golden fixtures for nn::AST and io::load_hf_ast (tests/golden/nn_ast_golden_test.cpp).

transformers is not installed, so the reference is a small PyTorch module written here with
Hugging Face ASTForAudioClassification's semantics (eager attention, pre-norm layers, exact GELU,
LayerNorm eps 1e-12, pooled = (cls + dist) / 2, head LayerNorm + Linear) and its parameter names.

Weights are NOT stored (the 2-layer 768-wide model alone would be 57 MB). Every parameter and
input comes from a closed-form generator that tests/golden/nn_ast_golden_test.cpp implements
identically; the fixture's metadata "spec" maps each tensor name to [scale, offset]:

    seed  = FNV-1a 64 of the tensor name (UTF-8)
    z_i   = splitmix64 finaliser of seed + (i + 1) * 0x9E3779B97F4A7C15   (uint64, wrapping)
    u_i   = (z_i >> 40) * 2^-24                                             (exact, in [0, 1))
    x_i   = float32(offset + scale * (2 u_i - 1))     computed in float64, then rounded once

scale is a power of two, so scale * (2u - 1) and the sum are exact in float64 and the single
rounding to float32 is the same in numpy and C++ whether or not the compiler fuses multiply-adds.
"""
import json
import math

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from golden import safetensors_io as st
from golden.closed_form import closed_form, fnv1a64, pow2  # noqa: F401  (shared with C++)


# ---- HF-semantics reference model ------------------------------------------------------------

class Group(nn.Module):
    pass


class SelfAttention(nn.Module):
    def __init__(self, d, heads):
        super().__init__()
        self.heads = heads
        self.query = nn.Linear(d, d)
        self.key = nn.Linear(d, d)
        self.value = nn.Linear(d, d)

    def forward(self, x):
        b, l, d = x.shape
        h, dh = self.heads, d // self.heads
        split = lambda t: t.view(b, l, h, dh).permute(0, 2, 1, 3)
        q, k, v = split(self.query(x)), split(self.key(x)), split(self.value(x))
        scores = torch.matmul(q, k.transpose(-1, -2)) / math.sqrt(dh)
        probs = torch.softmax(scores, dim=-1)
        return torch.matmul(probs, v).permute(0, 2, 1, 3).reshape(b, l, d)


class Layer(nn.Module):
    def __init__(self, d, heads, mlp, eps):
        super().__init__()
        self.attention = Group()
        self.attention.attention = SelfAttention(d, heads)
        self.attention.output = Group()
        self.attention.output.dense = nn.Linear(d, d)
        self.intermediate = Group()
        self.intermediate.dense = nn.Linear(d, mlp * d)
        self.output = Group()
        self.output.dense = nn.Linear(mlp * d, d)
        self.layernorm_before = nn.LayerNorm(d, eps=eps)
        self.layernorm_after = nn.LayerNorm(d, eps=eps)

    def forward(self, x):
        a = self.attention.output.dense(self.attention.attention(self.layernorm_before(x)))
        h = x + a
        m = self.output.dense(F.gelu(self.intermediate.dense(self.layernorm_after(h))))
        return h + m


class ASTForAudioClassification(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        d = cfg["hidden_size"]
        self.cfg = cfg
        f_dim = (cfg["num_mel_bins"] - 16) // cfg["fstride"] + 1
        t_dim = (cfg["max_length"] - 16) // cfg["tstride"] + 1
        body = Group()
        body.embeddings = Group()
        body.embeddings.cls_token = nn.Parameter(torch.zeros(1, 1, d))
        body.embeddings.distillation_token = nn.Parameter(torch.zeros(1, 1, d))
        body.embeddings.position_embeddings = nn.Parameter(torch.zeros(1, f_dim * t_dim + 2, d))
        body.embeddings.patch_embeddings = Group()
        body.embeddings.patch_embeddings.projection = nn.Conv2d(
            1, d, kernel_size=(16, 16), stride=(cfg["fstride"], cfg["tstride"]))
        body.encoder = Group()
        body.encoder.layer = nn.ModuleList(
            [Layer(d, cfg["num_heads"], cfg["mlp_ratio"], cfg["layer_norm_eps"]) for _ in range(cfg["num_layers"])])
        body.layernorm = nn.LayerNorm(d, eps=cfg["layer_norm_eps"])
        self.audio_spectrogram_transformer = body
        self.classifier = Group()
        self.classifier.layernorm = nn.LayerNorm(d, eps=cfg["layer_norm_eps"])
        self.classifier.dense = nn.Linear(d, cfg["num_classes"])

    def forward(self, fbank):
        body = self.audio_spectrogram_transformer
        e = body.embeddings
        x = fbank.unsqueeze(1).transpose(2, 3)                       # (B,1,F,T)
        x = e.patch_embeddings.projection(x).flatten(2).transpose(1, 2)
        b = x.shape[0]
        x = torch.cat((e.cls_token.expand(b, -1, -1), e.distillation_token.expand(b, -1, -1), x), dim=1)
        x = x + e.position_embeddings
        for layer in body.encoder.layer:
            x = layer(x)
        hidden = body.layernorm(x)
        pooled = (hidden[:, 0] + hidden[:, 1]) / 2
        logits = self.classifier.dense(self.classifier.layernorm(pooled))
        return hidden, pooled, logits


def spec_for(name, shape):
    """[scale, offset] of the closed-form value of a parameter (see the module docstring)."""
    leaf = name.rsplit(".", 1)[-1]
    if "layernorm" in name:
        return [2.0 ** -3, 1.0] if leaf == "weight" else [2.0 ** -4, 0.0]
    if leaf == "bias":
        return [2.0 ** -4, 0.0]
    if leaf in ("cls_token", "distillation_token", "position_embeddings"):
        return [2.0 ** -1, 0.0]
    fan_in = int(np.prod(shape[1:]))
    return [pow2(math.sqrt(3.0 / fan_in)), 0.0]


def _model_case(out_dir, file_name, cfg, batch, grad_names, grad_rows=None):
    torch.manual_seed(0)
    model = ASTForAudioClassification(cfg)
    spec = {}
    with torch.no_grad():
        for name, p in model.named_parameters():
            spec[name] = spec_for(name, list(p.shape))
            p.copy_(torch.from_numpy(closed_form(name, list(p.shape), *spec[name])))
    shape_in = [batch, cfg["max_length"], cfg["num_mel_bins"]]
    spec["input.fbank"] = [1.0, 0.0]
    spec["upstream.logits"] = [1.0, 0.0]
    spec["upstream.embedding"] = [1.0, 0.0]
    fbank = torch.from_numpy(closed_form("input.fbank", shape_in, 1.0))
    hidden, pooled, logits = model(fbank)
    g_logits = torch.from_numpy(closed_form("upstream.logits", list(logits.shape), 1.0))
    g_emb = torch.from_numpy(closed_form("upstream.embedding", list(pooled.shape), 1.0))
    loss = (logits * g_logits).sum() + (pooled * g_emb).sum()
    loss.backward()
    params = dict(model.named_parameters())
    tensors = {
        "embedding": pooled.detach(),
        "logits": logits.detach(),
        "hidden_cls": hidden[:, :2].detach().contiguous(),
        "loss": loss.detach().reshape(1),
        # generator check: the first values of one parameter, exactly as generated
        "check.cls_token": params["audio_spectrogram_transformer.embeddings.cls_token"].detach()[0, 0, :16].clone(),
    }
    # (No key bias: softmax ignores a constant shift of the scores, so its gradient is 0 up to
    # rounding noise on both sides.)
    for name in grad_names:
        g = params[name].grad
        if grad_rows and name in grad_rows:
            g = g[: grad_rows[name]]
        tensors["grad." + name] = g.contiguous()
    st.save(out_dir / file_name, tensors,
            {"config": json.dumps(cfg), "spec": json.dumps(spec), "batch": str(batch),
             "generator": "scripts/golden/models_ast.py closed_form"})
    size = (out_dir / file_name).stat().st_size
    print(f"  models_ast: {file_name}: {sum(p.numel() for p in model.parameters())} params, "
          f"logits[0,:3] = {logits[0, :3].tolist()}, {size} bytes")


def adapt_original(pos, f0, t0, f_dim, t_dim):
    """The original ast_models.py adaptation, with its constants (12, 101, 6, 50) generalised to
    the source grid (f0, t0)."""
    d = pos.shape[2]
    new = pos[:, 2:, :].detach().reshape(1, f0 * t0, d).transpose(1, 2).reshape(1, d, f0, t0)
    if t_dim < t0:
        new = new[:, :, :, t0 // 2 - int(t_dim / 2): t0 // 2 - int(t_dim / 2) + t_dim]
    else:
        new = F.interpolate(new, size=(f0, t_dim), mode="bilinear")
    if f_dim < f0:
        new = new[:, :, f0 // 2 - int(f_dim / 2): f0 // 2 - int(f_dim / 2) + f_dim, :]
    elif f_dim > f0:
        new = F.interpolate(new, size=(f_dim, t_dim), mode="bilinear")
    new = new.reshape(1, d, f_dim * t_dim).transpose(1, 2)
    return torch.cat([pos[:, :2, :].detach(), new], dim=1)


def _posembed(out_dir):
    grid = lambda frames, mel: ((mel - 16) // 10 + 1, (frames - 16) // 10 + 1)
    d = 8
    cases = {  # name: (source frames, source mel, target frames, target mel), strides 10/10
        "crop_time": (1024, 128, 298, 128),      # 12x101 -> 12x29 (the 1024 -> 298 case)
        "interp_time": (128, 128, 298, 128),     # 12x12  -> 12x29
        "crop_both": (1024, 128, 298, 64),       # 12x101 -> 5x29
        "interp_both": (298, 64, 1024, 128),     # 5x29   -> 12x101
    }
    tensors, meta = {}, {}
    for name, (sf, sm, tf, tm) in cases.items():
        f0, t0 = grid(sf, sm)
        f1, t1 = grid(tf, tm)
        src_name = f"pos.{name}"
        pos = torch.from_numpy(closed_form(src_name, [1, 2 + f0 * t0, d], 0.5))
        tensors[f"adapted.{name}"] = adapt_original(pos, f0, t0, f1, t1).contiguous()
        meta[name] = [sf, sm, tf, tm, f0, t0, f1, t1]
    st.save(out_dir / "ast_posembed.safetensors", tensors,
            {"cases": json.dumps(meta), "dim": str(d), "source_scale": "0.5",
             "generator": "scripts/golden/models_ast.py closed_form, name pos.<case>"})
    print(f"  models_ast: ast_posembed.safetensors: {len(cases)} adaptation cases")


def _hf_checkpoint(out_dir):
    """A small checkpoint in Hugging Face's layout (model.safetensors + config.json, HF names and
    ASTConfig keys) made for 512 frames: what a user's fine-tuned HF AST looks like. expected.safetensors
    holds the embedding and logits of the model imported for 298 frames (position embeddings adapted
    by the original code's rule) on the closed-form input "input.fbank" (1, 298, 128)."""
    folder = out_dir / "hf_ast_small"
    folder.mkdir(exist_ok=True)
    hf = {"architectures": ["ASTForAudioClassification"], "model_type": "audio-spectrogram-transformer",
          "hidden_size": 32, "num_hidden_layers": 2, "num_attention_heads": 2, "intermediate_size": 128,
          "hidden_act": "gelu", "layer_norm_eps": 1e-12, "patch_size": 16, "qkv_bias": True,
          "frequency_stride": 10, "time_stride": 10, "max_length": 512, "num_mel_bins": 128,
          "id2label": {str(i): name for i, name in enumerate(
              ["Speech", "Music", "Click", "Tap", "Engine", "Rain", "Silence"])}}
    cfg = dict(num_layers=2, hidden_size=32, num_heads=2, mlp_ratio=4, fstride=10, tstride=10,
               max_length=512, num_mel_bins=128, num_classes=7, layer_norm_eps=1e-12)
    torch.manual_seed(7)
    src = ASTForAudioClassification(cfg)
    with torch.no_grad():  # PyTorch's default inits for the layers; tokens as HF's randn * 0.02 x 25
        e = src.audio_spectrogram_transformer.embeddings
        for t in (e.cls_token, e.distillation_token, e.position_embeddings):
            t.copy_(torch.randn(t.shape) * 0.5)
    state = {k: v.detach().contiguous() for k, v in src.state_dict().items()}
    st.save(folder / "model.safetensors", state, {"format": "pt"})
    (folder / "config.json").write_text(json.dumps(hf, indent=2) + "\n")

    dst_cfg = dict(cfg, max_length=298)
    dst = ASTForAudioClassification(dst_cfg)
    f0, t0 = (128 - 16) // 10 + 1, (512 - 16) // 10 + 1
    f1, t1 = f0, (298 - 16) // 10 + 1
    adapted = dict(state)
    key = "audio_spectrogram_transformer.embeddings.position_embeddings"
    adapted[key] = adapt_original(state[key], f0, t0, f1, t1).contiguous()
    dst.load_state_dict(adapted, strict=True)
    fbank = torch.from_numpy(closed_form("input.fbank", [1, 298, 128], 1.0))
    with torch.no_grad():
        _, pooled, logits = dst(fbank)
    st.save(folder / "expected.safetensors", {"embedding": pooled.contiguous(), "logits": logits.contiguous()},
            {"input": "closed_form('input.fbank', (1, 298, 128), scale 1)", "frames": "298",
             "generator": "scripts/golden/models_ast.py _hf_checkpoint"})
    print(f"  models_ast: hf_ast_small/: 512-frame HF checkpoint, logits {logits[0, :3].tolist()}")


def generate(out_dir):
    torch.set_num_threads(1)
    tiny = dict(num_layers=4, hidden_size=192, num_heads=3, mlp_ratio=4, fstride=16, tstride=16,
                max_length=298, num_mel_bins=128, num_classes=10, layer_norm_eps=1e-12)
    p = "audio_spectrogram_transformer."
    _model_case(out_dir, "ast_tiny.safetensors", tiny, 2, [
        p + "embeddings.cls_token", p + "embeddings.distillation_token", p + "embeddings.position_embeddings",
        p + "embeddings.patch_embeddings.projection.bias",
        p + "encoder.layer.0.attention.attention.query.weight",
        p + "encoder.layer.0.attention.attention.key.weight",
        p + "encoder.layer.1.attention.attention.value.bias",
        p + "encoder.layer.2.layernorm_before.weight",
        p + "encoder.layer.3.intermediate.dense.bias",
        p + "encoder.layer.3.output.dense.bias",
        p + "layernorm.weight", p + "layernorm.bias",
        "classifier.layernorm.weight", "classifier.dense.weight", "classifier.dense.bias"])
    base2 = dict(num_layers=2, hidden_size=768, num_heads=12, mlp_ratio=4, fstride=10, tstride=10,
                 max_length=298, num_mel_bins=128, num_classes=35, layer_norm_eps=1e-12)
    _model_case(out_dir, "ast_base2.safetensors", base2, 2, [
        p + "embeddings.cls_token", p + "embeddings.distillation_token",
        p + "embeddings.patch_embeddings.projection.bias",
        p + "encoder.layer.0.attention.attention.query.bias",
        p + "encoder.layer.0.attention.attention.key.weight",
        p + "encoder.layer.0.attention.output.dense.bias",
        p + "encoder.layer.0.layernorm_before.weight",
        p + "encoder.layer.1.attention.attention.value.weight",
        p + "encoder.layer.1.intermediate.dense.bias",
        p + "encoder.layer.1.output.dense.bias",
        p + "layernorm.bias",
        "classifier.dense.bias"],
        grad_rows={p + "encoder.layer.1.attention.attention.value.weight": 16,
                   p + "encoder.layer.0.attention.attention.key.weight": 16})
    _posembed(out_dir)
    _hf_checkpoint(out_dir)
