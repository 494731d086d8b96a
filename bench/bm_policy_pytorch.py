"""PyTorch reference for bench/bm_policy and bm_diffusion (Diffusion Policy, quick preset), run on
this machine in the same session. Needs Debian's torch/torchvision (/usr/bin/python3); run as
  OMP_WAIT_POLICY=PASSIVE GLIBC_TUNABLES=glibc.malloc.hugetlb=1 /usr/bin/python3 bench/bm_policy_pytorch.py
from the repository root. The U-Net is scripts/golden/diffusion.py's Unet1D (the module the golden
fixtures come from: the same architecture and 6.25 M parameters as nn::ConditionalUnet1D).
Prints medians of wall time (perf_counter) and CPU time (process_time, all threads) in ms."""
import sys

import torch
import torch.nn as nn
import torchvision

sys.path.insert(0, "scripts")
from golden.diffusion import Unet1D  # noqa: E402
from torch_timing import timed  # noqa: E402


class SpatialSoftmaxEncoder(nn.Module):
    """ResNet-18 GroupNorm backbone + 1x1 conv to 32 keypoints + spatial softmax + Linear(64, 64)."""

    def __init__(self):
        super().__init__()
        r = torchvision.models.resnet18(norm_layer=lambda c: nn.GroupNorm(c // 16, c))
        self.backbone = nn.Sequential(*list(r.children())[:-2])
        self.kp = nn.Conv2d(512, 32, 1)
        self.proj = nn.Linear(64, 64)

    def forward(self, x):
        h = self.kp(self.backbone(x))
        b, k, hh, ww = h.shape
        att = torch.softmax(h.reshape(b * k, hh * ww), dim=-1)
        py, px = torch.meshgrid(torch.linspace(-1, 1, hh), torch.linspace(-1, 1, ww), indexing="ij")
        xy = torch.stack([(att * px.reshape(1, -1)).sum(-1), (att * py.reshape(1, -1)).sum(-1)], -1)
        return self.proj(xy.reshape(b, 2 * k))


def main():
    torch.manual_seed(0)
    unet = Unet1D(3, 2 * (64 + 192), 128, (64, 128, 256), 5, 8)
    print("unet params %.2f M" % (sum(p.numel() for p in unet.parameters()) / 1e6))
    enc = SpatialSoftmaxEncoder().eval()
    unet.eval()
    x1, g1 = torch.randn(1, 16, 3), torch.randn(1, 512)
    frame = torch.rand(1, 3, 108, 144) * 2 - 1
    for threads in (1, 2):
        torch.set_num_threads(threads)
        with torch.no_grad():
            f = timed(lambda: unet(x1, torch.tensor([42.0]), g1), 3, 30)
            d8 = timed(lambda: [unet(x1, torch.tensor([float(12 * t)]), g1) for t in range(8)], 3, 10)
            e = timed(lambda: enc(frame), 3, 10)
            act8 = timed(lambda: (enc(frame), [unet(x1, torch.tensor([float(12 * t)]), g1) for t in range(8)]), 3, 10)
            act16 = timed(lambda: (enc(frame), [unet(x1, torch.tensor([float(6 * t)]), g1) for t in range(16)]), 3, 10)
        print(f"threads {threads}: unet forward b1 {f[0]:.2f} ms wall / {f[1]:.2f} CPU; 8 forwards {d8[0]:.1f} / {d8[1]:.1f}; "
              f"encoder 1 frame 108x144 {e[0]:.1f} / {e[1]:.1f}; act K=8 {act8[0]:.1f} / {act8[1]:.1f}; "
              f"act K=16 {act16[0]:.1f} / {act16[1]:.1f}")
    torch.set_num_threads(2)
    unet.train()
    opt = torch.optim.AdamW(unet.parameters(), lr=1e-4, betas=(0.95, 0.999), weight_decay=1e-6)
    xb, gb, eps = torch.randn(64, 16, 3), torch.randn(64, 512), torch.randn(64, 16, 3)
    tb = torch.randint(0, 100, (64,)).float()

    def step():
        opt.zero_grad()
        nn.functional.mse_loss(unet(xb, tb, gb), eps).backward()
        opt.step()

    s = timed(step, 3, 7)
    print(f"threads 2: unet train step b64 {s[0]:.0f} ms wall / {s[1]:.0f} CPU")


if __name__ == "__main__":
    main()
