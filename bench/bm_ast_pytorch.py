#!/usr/bin/python3
"""PyTorch twin of bench/bm_ast.cpp, run by hand beside it (dev-time only):

    OMP_WAIT_POLICY=PASSIVE GLIBC_TUNABLES=glibc.malloc.hugetlb=1 /usr/bin/python3 bench/bm_ast_pytorch.py

Same model (the HF-semantics reference of scripts/golden/models_ast.py), same shapes: ast-base /
ast-tiny encoder forward at batch 1 on a 298 x 128 input (no grad), and a train step at batch 4
(forward, loss = mse(embedding, 0) + mse(logits, 0), backward, AdamW). torch.set_num_threads(2).
`--click` times bench/bm_click.cpp's fine-tuning steps instead (see click_steps). `--bf16` runs the
forward and the train step under torch.autocast("cpu", dtype=torch.bfloat16) (Linears and matmuls in
bfloat16 through oneDNN, the twin of bm_ast's `_medium` benchmarks, MatmulPrecision::kMedium).
Prints median wall and process-CPU milliseconds over the repeats after warm-up.

On AMD Zen 5 (family 26) Debian's OpenBLAS 0.3.21 falls back to its Haswell (AVX2) kernels
(OPENBLAS_VERBOSE=2 prints the core); OPENBLAS_CORETYPE=SkylakeX selects its AVX-512 kernels,
PyTorch's best configuration there (ast-base forward 318-321 ms against 475-562 ms, 2026-12-19).

If torch's BLAS is the reference netlib libblas (torch.__config__ says BLAS_INFO=generic and
/usr/lib/x86_64-linux-gnu/blas/libblas.so.3 is the only alternative, as on the 2026-12-12 machine),
every nn.Linear runs at ~4 GFLOP/s and the figures mean nothing. `--mkldnn` then converts the
Linears and the patch Conv2d to oneDNN (torch.utils.mkldnn.to_mkldnn, inference only) and times the
forward only; the attention's two batched matmuls stay on the BLAS, so the script also times them
alone ("attention bmm") to subtract.
"""
import contextlib
import pathlib
import sys

import torch
import torch.nn.functional as F
import torch.utils.mkldnn

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "scripts"))
from golden.models_ast import ASTForAudioClassification  # noqa: E402
from torch_timing import timed  # noqa: E402

PRESETS = {
    "ast-base": dict(num_layers=12, hidden_size=768, num_heads=12, fstride=10, tstride=10),
    "ast-tiny": dict(num_layers=4, hidden_size=192, num_heads=3, fstride=16, tstride=16),
}


def click_steps():
    """`--click`: twins of bench/bm_click.cpp's finetune-ast steps (one-logit head, BCE with logits
    and pos_weight 60, AdamW lr 1e-4) at its batch sizes; prints windows/s beside the times."""
    torch.set_num_threads(2)
    torch.manual_seed(0)
    cases = [("ast-tiny tstride 16", "ast-tiny", 16, 8), ("ast-tiny tstride 10", "ast-tiny", 10, 8),
             ("ast-tiny tstride 6", "ast-tiny", 6, 8), ("ast-base", "ast-base", 10, 4)]
    for label, preset, tstride, batch in cases:
        p = dict(PRESETS[preset], tstride=tstride)
        cfg = dict(p, mlp_ratio=4, max_length=298, num_mel_bins=128, num_classes=1, layer_norm_eps=1e-12)
        model = ASTForAudioClassification(cfg)
        model.train()
        opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
        x = torch.randn(batch, 298, 128)
        y = torch.zeros(batch, 1)
        y[0] = 1.0
        pw = torch.tensor([60.0])

        def step():
            opt.zero_grad()
            _, _, logits = model(x)
            F.binary_cross_entropy_with_logits(logits, y, pos_weight=pw).backward()
            opt.step()

        w, c = timed(step, 1, 2 if preset == "ast-base" else 5)
        print(f"finetune {label} b{batch}: wall {w:.1f} ms, cpu {c:.1f} ms, {batch / w * 1e3:.2f} windows/s")


def main():
    if "--click" in sys.argv:
        click_steps()
        return
    mkldnn = "--mkldnn" in sys.argv
    bf16 = "--bf16" in sys.argv

    def precision():
        return torch.autocast("cpu", dtype=torch.bfloat16) if bf16 else contextlib.nullcontext()

    tag = " (autocast bf16)" if bf16 else ""
    torch.set_num_threads(2)
    torch.manual_seed(0)
    for name, p in PRESETS.items():
        cfg = dict(p, mlp_ratio=4, max_length=298, num_mel_bins=128, num_classes=527, layer_norm_eps=1e-12)
        model = ASTForAudioClassification(cfg)
        x1 = torch.randn(1, 298, 128)
        model.eval()
        if mkldnn:
            model = torch.utils.mkldnn.to_mkldnn(model)
            q = torch.randn(1, p["num_heads"], 350 if name == "ast-base" else 146, 64)

            def bmm():
                with torch.no_grad():
                    for _ in range(cfg["num_layers"]):
                        torch.matmul(torch.softmax(torch.matmul(q, q.transpose(-1, -2)), -1), q)

            w, c = timed(bmm, 1, 5)
            print(f"{name} attention bmm + softmax, all layers: wall {w:.1f} ms, cpu {c:.1f} ms")

        def fwd():
            with torch.no_grad(), precision():
                model(x1)

        w, c = timed(fwd, 2, 5 if name == "ast-base" else 20)
        print(f"{name} forward b1{' (oneDNN linears)' if mkldnn else ''}{tag}: wall {w:.1f} ms, cpu {c:.1f} ms")
        if mkldnn:
            continue
        x4 = torch.randn(4, 298, 128)
        model.train()
        opt = torch.optim.AdamW(model.parameters(), lr=1e-5)

        def step():
            opt.zero_grad()
            with precision():
                _, emb, logits = model(x4)
                loss = F.mse_loss(emb, torch.zeros_like(emb)) + F.mse_loss(logits, torch.zeros_like(logits))
            loss.backward()
            opt.step()

        w, c = timed(step, 1, 2 if name == "ast-base" else 5)
        print(f"{name} train step b4{tag}: wall {w:.1f} ms, cpu {c:.1f} ms")


if __name__ == "__main__":
    main()
