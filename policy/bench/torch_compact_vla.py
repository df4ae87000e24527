#!/usr/bin/python3
"""The compact VLA's architecture in PyTorch, timed the way `ttvla bench policy` times ours.

Same layers, shapes and LoRA placement as policy/include/ttvla/policy/model.h:
  640x480 RGB8 -> 5x5 area average -> 128x96 in [-1, 1]
  conv1 5x5/2 -> ReLU -> conv2 3x3/2 -> FiLM1 -> ReLU -> conv3 3x3 -> FiLM2 -> ReLU
  -> conv4 3x3 -> FiLM3 -> ReLU -> spatial softmax keypoints
  instruction -> EmbeddingBag(mean); [keypoints, proprio, embedding] -> fc1 -> fc2 -> head (7 x 256)
  LoRA (r 32, alpha 16) on fc1, fc2, head.
Figures (milliseconds, median over --iterations):
  torch_forward_ms_p50          batch 1 from a 640x480 uint8 frame, downscale included, no grad
  torch_lora_backward_k8_ms_p50 log-likelihood gradient over 8 transitions w.r.t. the LoRA
                                parameters, from cached fusion inputs (the learner's path)
Run with Debian's python3-torch from /usr/bin/python3; thread counts are pinned by --threads.
Prints one JSON object on stdout.
"""
import argparse
import json
import os
import sys
import time

# The BLAS behind Debian's torch (OpenBLAS with libopenblas0-pthread) reads its thread count at
# load time: pin it before the import, to the same count as torch's own pool.
_threads = next((sys.argv[i + 1] for i, a in enumerate(sys.argv[:-1]) if a == "--threads"), "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", _threads)
os.environ.setdefault("OMP_NUM_THREADS", _threads)

import torch  # noqa: E402
import torch.nn as nn
import torch.nn.functional as F


class LoraLinear(nn.Module):
    def __init__(self, fan_in, fan_out, rank=0, alpha=16.0):
        super().__init__()
        self.base = nn.Linear(fan_in, fan_out)
        self.rank = rank
        if rank:
            self.A = nn.Parameter(torch.randn(rank, fan_in) / rank)
            self.B = nn.Parameter(torch.full((fan_out, rank), 0.01))
            self.scale = alpha / rank

    def forward(self, x):
        y = self.base(x)
        if self.rank:
            y = y + self.scale * (x @ self.A.t()) @ self.B.t()
        return y


class CompactVla(nn.Module):
    def __init__(self, channels=(32, 32, 64, 64), embed_dim=64, hidden=256, proprio_dims=8, buckets=4096, rank=32):
        super().__init__()
        c = channels
        self.conv1 = nn.Conv2d(3, c[0], 5, 2, 2)
        self.conv2 = nn.Conv2d(c[0], c[1], 3, 2, 1)
        self.conv3 = nn.Conv2d(c[1], c[2], 3, 1, 1)
        self.conv4 = nn.Conv2d(c[2], c[3], 3, 1, 1)
        self.films = nn.ModuleList([nn.Linear(embed_dim, 2 * c[i + 1]) for i in range(3)])
        self.embedding = nn.EmbeddingBag(buckets, embed_dim, mode="mean")
        fused = 2 * c[3] + proprio_dims + embed_dim
        self.fc1 = LoraLinear(fused, hidden, rank)
        self.fc2 = LoraLinear(hidden, hidden, rank)
        self.head = LoraLinear(hidden, 7 * 256, rank)

    @staticmethod
    def film(x, gb):
        gamma, beta = gb.chunk(2, dim=-1)
        return x * (1 + gamma[:, :, None, None]) + beta[:, :, None, None]

    @staticmethod
    def spatial_softmax(x):
        n, c, h, w = x.shape
        p = F.softmax(x.reshape(n, c, h * w), dim=-1).reshape(n, c, h, w)
        xs = torch.linspace(-1, 1, w)
        ys = torch.linspace(-1, 1, h)
        kx = (p.sum(2) * xs).sum(-1)
        ky = (p.sum(3) * ys).sum(-1)
        return torch.stack([kx, ky], dim=-1).reshape(n, 2 * c)

    def features(self, frame_u8, proprio, tokens, offsets):
        x = frame_u8.permute(2, 0, 1).unsqueeze(0).float()
        x = F.avg_pool2d(x, 5) / 127.5 - 1.0
        e = self.embedding(tokens, offsets)
        h = F.relu(self.conv1(x))
        h = F.relu(self.film(self.conv2(h), self.films[0](e)))
        h = F.relu(self.film(self.conv3(h), self.films[1](e)))
        h = F.relu(self.film(self.conv4(h), self.films[2](e)))
        return torch.cat([self.spatial_softmax(h), proprio, e], dim=-1)

    def logits(self, fused):
        h = F.relu(self.fc1(fused))
        h = F.relu(self.fc2(h))
        return self.head(h).reshape(-1, 7, 256)


def blas_library():
    """The BLAS actually mapped into this process (Debian's torch links the generic libblas.so.3)."""
    with open("/proc/self/maps") as maps:
        text = maps.read()
    for name in ("openblas", "blis", "mkl", "atlas"):
        if name in text:
            return name
    return "reference (install libopenblas0-pthread: the reference BLAS is ~40x slower)"


def median_ms(fn, iterations, warmup=10):
    times = []
    for i in range(iterations + warmup):
        t0 = time.perf_counter()
        fn()
        if i >= warmup:
            times.append((time.perf_counter() - t0) * 1e3)
    times.sort()
    return times[len(times) // 2]


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--iterations", type=int, default=200)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.set_num_interop_threads(args.threads)
    torch.manual_seed(0)

    model = CompactVla().eval()
    for p in model.parameters():
        p.requires_grad_(False)
    lora = [m.A for m in (model.fc1, model.fc2, model.head)] + [m.B for m in (model.fc1, model.fc2, model.head)]
    for p in lora:
        p.requires_grad_(True)

    frame = torch.randint(0, 256, (480, 640, 3), dtype=torch.uint8)
    proprio = torch.randn(1, 8)
    tokens = torch.randint(0, 4096, (40,))
    offsets = torch.tensor([0])

    def forward():
        with torch.inference_mode():
            logits = model.logits(model.features(frame, proprio, tokens, offsets))
            torch.log_softmax(logits, dim=-1)

    k = 8
    with torch.no_grad():
        fused = torch.cat([model.features(torch.randint(0, 256, (480, 640, 3), dtype=torch.uint8), proprio, tokens,
                                          offsets) for _ in range(k)])
    actions = torch.randint(0, 256, (k, 7))
    weight = torch.ones(k)

    def lora_backward():
        for p in lora:
            p.grad = None
        logp = torch.log_softmax(model.logits(fused), dim=-1).gather(-1, actions[..., None]).squeeze(-1).sum(-1)
        (weight * logp).sum().backward()

    result = {
        "torch_version": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "torch_blas": blas_library(),
        "torch_forward_ms_p50": median_ms(forward, args.iterations),
        "torch_lora_backward_k8_ms_p50": median_ms(lora_backward, args.iterations),
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
