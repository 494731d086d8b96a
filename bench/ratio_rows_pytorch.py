#!/usr/bin/python3
"""The PyTorch peer of every row of bench/ratios.sh (issue #22's table), dev-time only.

    bench/ratios.sh runs it; by hand:
    OPENBLAS_CORETYPE=SkylakeX OMP_WAIT_POLICY=PASSIVE GLIBC_TUNABLES=glibc.malloc.hugetlb=1 \
        /usr/bin/python3 bench/ratio_rows_pytorch.py [ROW ...]

Prints one line per row, `ROW <name> <median wall ms> <median process-CPU ms>`, in the order asked
(all rows when none is named). The rows and what ipress runs for each (bench/ratios.sh):

  ast_base_fwd_b1     torch.nn.TransformerEncoder (12 x 768, 12 heads, 3072, GELU, norm_first,
                      batch_first, dropout 0) on 350 tokens, eval + no_grad: PyTorch's fused encoder
                      fast path. ipress: BM_ast_base_forward_b1/2 (the whole AST: patch embedding,
                      encoder, head), 2 threads.
  ast_base_train_b4   the same encoder in train mode at batch 4, loss mse(out, 0), AdamW.
                      ipress: BM_ast_base_train_step_b4/2 (the whole AST, AdamW).
  resnet18_train_b8   torchvision ResNet-18 (BatchNorm), 8 x 3 x 216 x 288, cross-entropy, Adam.
                      ipress: BM_resnet_train_step/216/288/2.
  fbank_3s            torchaudio.compliance.kaldi.fbank, 3 s at 16 kHz -> 298 x 128, the better
                      of 1 and 2 threads. ipress: BM_fbank_3s (2 threads).
  dp_act_paper_k8_t1  one control step of the paper policy, 1 thread: the ResNet-18 GN + spatial
                      softmax encoder (bm_policy_pytorch.py's) on one 216 x 288 frame (the other history frame is cached,
                      as ipress caches it) and 8 DDIM denoising passes of the U-Net (256, 512, 1024),
                      global condition 2 x (64 + 768). ipress: BM_act_paper/8/1.
  dp_train_quick_b64  one quick training step, 2 threads: 128 frames 120 x 160 cropped to
                      108 x 144, the encoder above, the U-Net (64, 128, 256) with global condition
                      2 x (64 + 192), noise-prediction MSE, AdamW over encoder and U-Net.
                      ipress: BM_policy_train_step_b64/2.
  <row>_bf16          the row under torch.autocast("cpu", dtype=torch.bfloat16) (ast_base_fwd_b1:
                      weights and input in bfloat16, as its fast path takes no autocast), for ipress's
                      _medium rows (ast_base_fwd_b1, ast_base_train_b4, resnet18_train_b8;
                      dp_act_paper_k8_t1_medium and dp_train_quick_b64_medium meet the float32
                      peer only: torch 1.13's group_norm under autocast fails on the bfloat16
                      output of the convolution before it).
"""
import contextlib
import os
import pathlib
import sys

# The rows' thread counts: RATIO_THREADS when set (bench/ratios.sh times fbank_3s at 1 and at 2
# and keeps the better), else the row's own. OpenBLAS keeps its own pool, which
# torch.set_num_threads does not bound: its size is set here, before torch is imported.
ROW_THREADS = {"fbank_3s": 1, "dp_act_paper_k8_t1": 1}
THREADS = int(os.environ.get("RATIO_THREADS", "0")) or max(
    [ROW_THREADS.get(a, 2) for a in sys.argv[1:]] or [2])
os.environ["OPENBLAS_NUM_THREADS"] = str(THREADS)

import torch  # noqa: E402
import torch.nn as nn  # noqa: E402
import torch.nn.functional as F  # noqa: E402
import torchaudio  # noqa: E402
import torchvision  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "scripts"))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from bm_policy_pytorch import SpatialSoftmaxEncoder as KeypointEncoder  # noqa: E402
from golden.diffusion import Unet1D  # noqa: E402
from torch_timing import timed  # noqa: E402


def ast_base_encoder():
    layer = nn.TransformerEncoderLayer(768, 12, 3072, activation="gelu", batch_first=True, norm_first=True,
                                       dropout=0.0)
    return nn.TransformerEncoder(layer, 12, enable_nested_tensor=False)


def precision(bf16):
    """torch.autocast to bfloat16 (the _bf16 rows: Linears, convolutions and matmuls in bfloat16
    through oneDNN), or nothing."""
    return torch.autocast("cpu", dtype=torch.bfloat16) if bf16 else contextlib.nullcontext()


def ast_base_fwd_b1(bf16=False):
    """bf16: the encoder's weights and input in bfloat16 (the fused fast path does not take
    autocast)."""
    torch.set_num_threads(THREADS)
    enc = ast_base_encoder().eval()
    x = torch.randn(1, 350, 768)
    if bf16:
        enc, x = enc.to(torch.bfloat16), x.to(torch.bfloat16)

    def fwd():
        with torch.no_grad():
            enc(x)
    return timed(fwd, 2, 7)


def ast_base_train_b4(bf16=False):
    torch.set_num_threads(THREADS)
    enc = ast_base_encoder().train()
    opt = torch.optim.AdamW(enc.parameters(), lr=1e-5)
    x = torch.randn(4, 350, 768)

    def step():
        opt.zero_grad()
        with precision(bf16):
            loss = F.mse_loss(enc(x).float(), torch.zeros(4, 350, 768))
        loss.backward()
        opt.step()
    return timed(step, 1, 3)


def resnet18_train_b8(bf16=False):
    torch.set_num_threads(THREADS)
    model = torchvision.models.resnet18().train()
    adam = torch.optim.Adam(model.parameters())
    x = torch.randn(8, 3, 216, 288)
    targets = torch.tensor([1, 7, 42, 999, 0, 3, 500, 77])

    def step():
        adam.zero_grad()
        with precision(bf16):
            loss = F.cross_entropy(model(x).float(), targets)
        loss.backward()
        adam.step()
    return timed(step, 2, 5)


def fbank_3s():
    torch.set_num_threads(THREADS)
    wave = torch.randn(1, 48000) * 0.1
    return timed(lambda: torchaudio.compliance.kaldi.fbank(
        wave, num_mel_bins=128, sample_frequency=16000, frame_length=25, frame_shift=10, dither=0.0,
        window_type="hanning", htk_compat=True, use_energy=False), 5, 50)


def dp_act_paper_k8_t1():
    torch.set_num_threads(THREADS)
    enc = KeypointEncoder().eval()
    unet = Unet1D(3, 2 * (64 + 768), 128, (256, 512, 1024), 5, 8).eval()
    frame = torch.rand(1, 3, 216, 288) * 2 - 1
    x, cached, audio = torch.randn(1, 16, 3), torch.randn(1, 64), torch.randn(1, 2 * 768)

    def act():
        with torch.no_grad():
            feat = enc(frame)
            cond = torch.cat([cached, feat, audio], 1)
            s = x
            for t in range(8):
                s = s - 0.1 * unet(s, torch.tensor([float(12 * (7 - t))]), cond)
    return timed(act, 2, 6)


def dp_train_quick_b64():
    torch.set_num_threads(THREADS)
    torch.manual_seed(4)
    enc = KeypointEncoder().train()
    unet = Unet1D(3, 2 * (64 + 192), 128, (64, 128, 256), 5, 8).train()
    opt = torch.optim.AdamW(list(enc.parameters()) + list(unet.parameters()), lr=1e-4, betas=(0.95, 0.999),
                            weight_decay=1e-6)
    images = torch.rand(128, 3, 120, 160)
    low_dim = torch.randn(64, 2, 192)
    actions = torch.randn(64, 16, 3)
    alphas = torch.cumprod(1 - torch.linspace(1e-4, 0.02, 100), 0)

    def step():
        opt.zero_grad()
        top = int(torch.randint(0, 13, (1,)))
        left = int(torch.randint(0, 17, (1,)))
        crop = images[:, :, top:top + 108, left:left + 144] * 2 - 1
        feat = enc(crop).reshape(64, 2, 64)
        cond = torch.cat([feat, low_dim], 2).reshape(64, -1)
        t = torch.randint(0, 100, (64,))
        eps = torch.randn_like(actions)
        a = alphas[t].reshape(64, 1, 1)
        noisy = a.sqrt() * actions + (1 - a).sqrt() * eps
        F.mse_loss(unet(noisy, t.float(), cond), eps).backward()
        opt.step()
    return timed(step, 1, 3)


ROWS = {f.__name__: f for f in (ast_base_fwd_b1, ast_base_train_b4, resnet18_train_b8, fbank_3s,
                                 dp_act_paper_k8_t1, dp_train_quick_b64)}
# (no bfloat16 twin of dp_act_paper_k8_t1: torch 1.13's group_norm takes neither autocast nor,
# inside this U-Net's step embedding, bfloat16 modules)
for _name in ("ast_base_fwd_b1", "ast_base_train_b4", "resnet18_train_b8"):
    ROWS[_name + "_bf16"] = (lambda f: lambda: f(bf16=True))(ROWS[_name])


def main():
    names = sys.argv[1:] or list(ROWS)
    for name in names:
        if name not in ROWS:
            sys.exit(f"ratio_rows_pytorch.py: unknown row '{name}' (known: {', '.join(ROWS)})")
    torch.randn(64, 64) @ torch.randn(64, 64)
    with open("/proc/self/maps") as maps:
        if "openblas" not in maps.read():
            print("warning: torch does not run OpenBLAS (install libopenblas0-pthread)", file=sys.stderr)
    if "RATIO_THREADS" not in os.environ and len({ROW_THREADS.get(n, 2) for n in names}) > 1:
        print(f"warning: rows of different thread counts in one process: all run at {THREADS}",
              file=sys.stderr)
    for name in names:
        torch.manual_seed(0)
        wall, cpu = ROWS[name]()
        print(f"ROW {name} {wall:.3f} {cpu:.3f}", flush=True)


if __name__ == "__main__":
    main()
