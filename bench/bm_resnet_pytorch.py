#!/usr/bin/python3
"""PyTorch twin of bench/bm_resnet.cpp, run by hand beside it (dev-time only):

    OMP_WAIT_POLICY=PASSIVE GLIBC_TUNABLES=glibc.malloc.hugetlb=1 /usr/bin/python3 bench/bm_resnet_pytorch.py

torchvision's resnet18 with the same shapes as bm_resnet:
  train step   BatchNorm, classifier (1000), batch 8, 3x216x288, zero_grad + cross-entropy +
               backward + Adam, 2 threads; 2 warm-up steps, median of 5
  forward      BatchNorm, eval, no grad, batch 1: 216x288 and 96x128, 1 and 2 threads
  gn spatial   GroupNorm (C/16 groups) backbone with avgpool and fc removed (the 1x1 keypoint conv,
               spatial softmax and Linear(64, 64) of ipress's head are < 0.1 % of the FLOPs),
               eval, batch 1: 108x144 and 216x288, 1 and 2 threads
Forwards: 2 warm-up, median of 20. Prints median wall and process-CPU (all threads) milliseconds.
`--train-only` times the train step alone (for rounds alternating with bm_resnet's train step).
`--bf16` also times the train step under torch.autocast("cpu", dtype=torch.bfloat16) (convolutions
and Linears in bfloat16 through oneDNN), the twin of bm_resnet's train_step_medium.
"""
import sys

import torch
import torch.nn as nn
import torchvision

from torch_timing import timed


def report(name, wall_cpu):
    print(f"{name:<44} wall {wall_cpu[0]:9.1f} ms   cpu {wall_cpu[1]:9.1f} ms", flush=True)


def main():
    torch.manual_seed(0)
    torch.set_num_threads(2)
    model = torchvision.models.resnet18()
    model.train()
    adam = torch.optim.Adam(model.parameters())
    x = torch.randn(8, 3, 216, 288)
    targets = torch.tensor([1, 7, 42, 999, 0, 3, 500, 77])

    def step():
        adam.zero_grad()
        nn.functional.cross_entropy(model(x), targets).backward()
        adam.step()

    report("train step BN b8 216x288, 2 threads", timed(step, 2, 5))
    if "--bf16" in sys.argv:
        def step_bf16():
            adam.zero_grad()
            with torch.autocast("cpu", dtype=torch.bfloat16):
                loss = nn.functional.cross_entropy(model(x), targets)
            loss.backward()
            adam.step()

        report("train step BN b8 216x288, autocast bf16", timed(step_bf16, 2, 5))
    if "--train-only" in sys.argv:
        return

    model.eval()
    gn = torchvision.models.resnet18(norm_layer=lambda c: nn.GroupNorm(c // 16, c))
    gn.avgpool = nn.Identity()
    gn.fc = nn.Identity()
    gn.eval()
    with torch.no_grad():
        for threads in (1, 2):
            torch.set_num_threads(threads)
            for h, w in ((216, 288), (96, 128)):
                xi = torch.randn(1, 3, h, w)
                report(f"forward BN b1 {h}x{w}, {threads} thread(s)", timed(lambda: model(xi), 2, 20))
            for h, w in ((108, 144), (216, 288)):
                xi = torch.randn(1, 3, h, w)
                report(f"GN backbone b1 {h}x{w}, {threads} thread(s)", timed(lambda: gn(xi), 2, 20))


if __name__ == "__main__":
    main()
