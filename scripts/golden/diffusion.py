"""Golden fixtures for the diffusion and vision areas.

- diffusion_scheduler.safetensors: one DDPM step (fixed_small, epsilon, clip) and one DDIM step
  (eta 0, set_alpha_to_one) on fixed inputs, plus the squaredcos_cap_v2 schedule. diffusers is not
  installed, so its formulas (v0.11.1 scheduling_ddpm.py / scheduling_ddim.py, float32 tensors as
  diffusers keeps them) are written out below.
- diffusion_unet1d.safetensors: a small ConditionalUnet1D (written here after Diffusion Policy's
  conditional_unet1d.py / conv1d_components.py structure, same parameter names) with its
  state_dict, inputs, output and the gradients of sum(y * gy).
- vision_color.safetensors: torchvision.transforms.functional adjust_brightness / contrast /
  saturation / hue / sharpness on small float images in [0, 1].
"""
import math

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
import torchvision.transforms.functional as TF

from golden import safetensors_io as st


# ---- schedulers (diffusers semantics) ---------------------------------------------------------

def _betas_squaredcos_cap_v2(n, max_beta=0.999):
    def alpha_bar(s):
        return math.cos((s + 0.008) / 1.008 * math.pi / 2) ** 2
    betas = [min(1 - alpha_bar((i + 1) / n) / alpha_bar(i / n), max_beta) for i in range(n)]
    return torch.tensor(betas, dtype=torch.float32)


def _ddpm_step(eps, t, x, noise, acp, alphas, betas):
    """diffusers DDPMScheduler.step with num_inference_steps == num_train_timesteps (prev = t-1),
    epsilon prediction, clip_sample, variance_type fixed_small."""
    a_t = acp[t]
    a_prev = acp[t - 1] if t > 0 else torch.tensor(1.0)
    b_t = 1 - a_t
    b_prev = 1 - a_prev
    x0 = (x - b_t ** 0.5 * eps) / a_t ** 0.5
    x0 = torch.clamp(x0, -1, 1)
    c0 = (a_prev ** 0.5 * betas[t]) / b_t
    ct = alphas[t] ** 0.5 * b_prev / b_t
    mean = c0 * x0 + ct * x
    var = torch.clamp(b_prev / b_t * betas[t], min=1e-20)
    if t > 0:
        mean = mean + var ** 0.5 * noise
    return mean


def _ddim_step(eps, t, x, acp, n, k):
    """diffusers DDIMScheduler.step, eta 0, set_alpha_to_one, epsilon, clip_sample."""
    prev = t - n // k
    a_t = acp[t]
    a_prev = acp[prev] if prev >= 0 else torch.tensor(1.0)
    x0 = (x - (1 - a_t) ** 0.5 * eps) / a_t ** 0.5
    x0 = torch.clamp(x0, -1, 1)
    return a_prev ** 0.5 * x0 + (1 - a_prev) ** 0.5 * eps


def _scheduler(out_dir):
    torch.manual_seed(6)
    n = 100
    betas = _betas_squaredcos_cap_v2(n)
    alphas = 1.0 - betas
    acp = torch.cumprod(alphas, dim=0)
    s = {"betas": betas, "alphas_cumprod": acp}
    x = torch.randn(2, 16, 3) * 1.5
    eps = torch.randn(2, 16, 3)
    noise = torch.randn(2, 16, 3)
    s["x"], s["eps"], s["noise"] = x, eps, noise
    for t in (99, 50, 0):
        s[f"ddpm.t{t}"] = _ddpm_step(eps, t, x, noise, acp, alphas, betas)
    k = 16
    timesteps = (np.arange(0, k) * (n // k)).round()[::-1].copy().astype(np.int64)
    s["ddim.timesteps_k16"] = timesteps
    for t in (90, 42, 0):
        s[f"ddim.k16.t{t}"] = _ddim_step(eps, t, x, acp, n, k)
    # add_noise: sqrt(acp[t]) x0 + sqrt(1 - acp[t]) noise, per-sample t
    ts = torch.tensor([3, 77])
    s["add_noise.t"] = ts
    s["add_noise.y"] = (acp[ts] ** 0.5).view(2, 1, 1) * x + ((1 - acp[ts]) ** 0.5).view(2, 1, 1) * noise
    st.save(out_dir / "diffusion_scheduler.safetensors", s, {"torch": torch.__version__})


# ---- ConditionalUnet1D (Diffusion Policy's structure and names) --------------------------------

class SinusoidalPosEmb(nn.Module):
    def __init__(self, dim):
        super().__init__()
        self.dim = dim

    def forward(self, x):
        half = self.dim // 2
        f = torch.exp(torch.arange(half) * -(math.log(10000) / (half - 1)))
        a = x[:, None] * f[None, :]
        return torch.cat((a.sin(), a.cos()), dim=-1)


class Conv1dBlock(nn.Module):
    def __init__(self, i, o, k, groups=8):
        super().__init__()
        self.block = nn.Sequential(nn.Conv1d(i, o, k, padding=k // 2), nn.GroupNorm(groups, o), nn.Mish())

    def forward(self, x):
        return self.block(x)


class CondResBlock(nn.Module):
    def __init__(self, i, o, cond_dim, k, groups):
        super().__init__()
        self.blocks = nn.ModuleList([Conv1dBlock(i, o, k, groups), Conv1dBlock(o, o, k, groups)])
        self.out_channels = o
        self.cond_encoder = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * o))
        self.residual_conv = nn.Conv1d(i, o, 1) if i != o else nn.Identity()

    def forward(self, x, cond):
        h = self.blocks[0](x)
        e = self.cond_encoder(cond).reshape(cond.shape[0], 2, self.out_channels, 1)
        h = e[:, 0] * h + e[:, 1]
        h = self.blocks[1](h)
        return h + self.residual_conv(x)


class Downsample1d(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.conv = nn.Conv1d(c, c, 3, 2, 1)

    def forward(self, x):
        return self.conv(x)


class Upsample1d(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.conv = nn.ConvTranspose1d(c, c, 4, 2, 1)

    def forward(self, x):
        return self.conv(x)


class Unet1D(nn.Module):
    def __init__(self, input_dim, global_cond_dim, dsed, down_dims, k, groups):
        super().__init__()
        dims = [input_dim] + list(down_dims)
        in_out = list(zip(dims[:-1], dims[1:]))
        cond_dim = dsed + global_cond_dim
        mid = down_dims[-1]
        self.mid_modules = nn.ModuleList([CondResBlock(mid, mid, cond_dim, k, groups),
                                          CondResBlock(mid, mid, cond_dim, k, groups)])
        self.diffusion_step_encoder = nn.Sequential(SinusoidalPosEmb(dsed), nn.Linear(dsed, 4 * dsed), nn.Mish(),
                                                    nn.Linear(4 * dsed, dsed))
        self.up_modules = nn.ModuleList()
        for (di, do) in reversed(in_out[1:]):
            self.up_modules.append(nn.ModuleList([CondResBlock(2 * do, di, cond_dim, k, groups),
                                                  CondResBlock(di, di, cond_dim, k, groups), Upsample1d(di)]))
        self.down_modules = nn.ModuleList()
        for idx, (di, do) in enumerate(in_out):
            last = idx == len(in_out) - 1
            self.down_modules.append(nn.ModuleList([CondResBlock(di, do, cond_dim, k, groups),
                                                    CondResBlock(do, do, cond_dim, k, groups),
                                                    Downsample1d(do) if not last else nn.Identity()]))
        self.final_conv = nn.Sequential(Conv1dBlock(dims[1], dims[1], k), nn.Conv1d(dims[1], input_dim, 1))

    def forward(self, sample, timesteps, global_cond):
        x = sample.moveaxis(-1, -2)
        g = torch.cat([self.diffusion_step_encoder(timesteps), global_cond], dim=-1)
        h = []
        for r1, r2, down in self.down_modules:
            x = r2(r1(x, g), g)
            h.append(x)
            x = down(x)
        for m in self.mid_modules:
            x = m(x, g)
        for r1, r2, up in self.up_modules:
            x = torch.cat((x, h.pop()), dim=1)
            x = up(r2(r1(x, g), g))
        return self.final_conv(x).moveaxis(-1, -2)


def _unet(out_dir):
    torch.manual_seed(7)
    cfg = dict(input_dim=3, global_cond_dim=10, dsed=16, down_dims=(8, 16, 32), k=5, groups=8)
    m = Unet1D(**cfg)
    with torch.no_grad():  # GroupNorm affine away from 1/0 so the test sees them
        for name, p in m.named_parameters():
            if ".block.1." in name:
                p.add_(torch.randn_like(p) * 0.2)
    s = {f"param.{k}": v.detach().clone() for k, v in m.state_dict().items()}
    sample = torch.randn(2, 8, 3).requires_grad_()
    t = torch.tensor([3.0, 71.0])
    gc = torch.randn(2, 10).requires_grad_()
    y = m(sample, t, gc)
    gy = torch.randn(y.shape)
    (y * gy).sum().backward()
    s.update({"sample": sample.detach(), "timesteps": t, "global_cond": gc.detach(), "y": y.detach(), "gy": gy,
              "grad.sample": sample.grad, "grad.global_cond": gc.grad})
    for k, v in m.named_parameters():
        s[f"grad.{k}"] = v.grad
    s["config"] = np.array([3, 10, 16, 8, 16, 32, 5, 8], dtype=np.int64)
    s["param_count"] = np.array([sum(p.numel() for p in m.parameters())], dtype=np.int64)
    st.save(out_dir / "diffusion_unet1d.safetensors", s, {"torch": torch.__version__})


# ---- vision: torchvision colour adjustments ----------------------------------------------------

def _vision(out_dir):
    torch.manual_seed(8)
    s = {}
    img = torch.rand(3, 7, 9)
    img[:, 0, 0] = torch.tensor([0.5, 0.5, 0.5])  # a grey pixel (hue undefined)
    img[:, 1, 1] = torch.tensor([1.0, 0.0, 0.0])
    img[:, 2, 2] = torch.tensor([0.2, 0.9, 0.9])
    s["img"] = img
    for f in (0.6, 1.3):
        s[f"brightness.{f}"] = TF.adjust_brightness(img, f)
        s[f"contrast.{f}"] = TF.adjust_contrast(img, f)
        s[f"saturation.{f}"] = TF.adjust_saturation(img, f)
        s[f"sharpness.{f}"] = TF.adjust_sharpness(img, f)
    for h in (-0.3, 0.1, 0.45):
        s[f"hue.{h}"] = TF.adjust_hue(img, h)
    s["grayscale"] = TF.rgb_to_grayscale(img)
    st.save(out_dir / "vision_color.safetensors", s, {"torchvision": __import__("torchvision").__version__})


def generate(out_dir):
    _scheduler(out_dir)
    _unet(out_dir)
    _vision(out_dir)
