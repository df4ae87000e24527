#!/usr/bin/python3
"""Writes a `ttvla-ppo-reference/1` file: the test-time learning math solved by PyTorch autograd
in float64, the independent side of `ttvla verify-reference` (format in
learner/include/ttvla/learner/reference.h).

Three cases on one network, h = relu(fc1(x)), z = fc2(h), logp = sum_d log_softmax(z_d)[a_d],
LoRA W' = W + (alpha / rank) B A on fc1 and fc2, only A and B trained:
  ratio_one  logp_old = logp (ratio 1, nothing clipped), max_grad_norm 10
  clipped    logp_old = logp + 0.4 N(0, 1), max_grad_norm 10
  clipped    the same with max_grad_norm 0.05 (below the gradient norm: the clip scales)
each one value-free clipped-PPO step with advantage = reward, the gradient, its global norm,
clip_grad_norm_ and one AdamW step; and two truncated-GAE problems (T 16, horizon 8). Every
number comes from one torch.Generator seeded with --seed, in a fixed order, so a run repeats.

The committed files, both made with Debian's torch 1.13 and OpenBLAS's SkylakeX kernel:
  OPENBLAS_CORETYPE=SkylakeX /usr/bin/python3 scripts/make-ppo-reference.py \
      --out tests/data/ppo_lora_reference.json                       (the defaults)
  OPENBLAS_CORETYPE=SkylakeX /usr/bin/python3 scripts/make-ppo-reference.py \
      --d-in 20 --hidden 24 --rank 8 --batch 8 --advantage-std 0.5 \
      --out tests/data/ppo_lora_reference_large.json
The second's gradients reach ~1 (advantages of normalised size), so that float32 rounding of
its small elements (1-3e-6) exceeds 1e-4 of them: the problem an elementwise comparison called a
mismatch. The first gives the committed file byte for byte. The BLAS kernel sets the summation order of
the long (dims * bins) products of the backward pass, so another one (OpenBLAS picks Haswell or
Zen on AMD CPUs; SkylakeX needs AVX-512) moves the gradients' last digits, ~1e-15 relative.
Needs python3-torch (deploy/install-deps.sh --bench); /usr/bin/python3 is the Python it is for.
"""
import argparse
import json
import sys

try:
    import torch
    import torch.nn.functional as F
except ImportError:
    sys.exit("make-ppo-reference: needs PyTorch: python3-torch (deploy/install-deps.sh --bench), "
             "run with /usr/bin/python3")

F64 = torch.float64
HYPER = {"alpha": 8.0, "clip_eps": 0.2, "lr": 1e-4, "weight_decay": 0.01, "betas": [0.9, 0.999],
         "adam_eps": 1e-8}
# (mode, max_grad_norm) per case.
CASES = [("ratio_one", 10.0), ("clipped", 10.0), ("clipped", 0.05)]
LOGP_OLD_NOISE = 0.4  # std of logp_old - logp in the clipped cases: a good share of ratios clip
GAE = [(0.99, 0.95), (0.0, 0.0)]  # (gamma, lambda); the second is TT-VLA's adv_t = delta_t
GAE_T, GAE_HORIZON = 16, 8
LORA = ["A1", "B1", "A2", "B2"]


def flat(t):
    return t.detach().flatten().tolist()


def draw_inputs(g, s, advantage_std):
    """The network, the adapters and the batch, drawn in the file's order."""
    d_in, d_h, d_out, r, b = s["d_in"], s["d_hidden"], s["dims"] * s["bins"], s["rank"], s["batch"]

    def randn(*shape):
        return torch.randn(*shape, generator=g, dtype=F64)

    return {
        "W1": randn(d_h, d_in) * d_in ** -0.5,
        "b1": randn(d_h) * 0.1,
        "W2": randn(d_out, d_h) * d_h ** -0.5,
        "b2": randn(d_out) * 0.1,
        # Adapters well away from zero (B = 0 would make dA vanish and leave A untested).
        "A1": randn(r, d_in) * 0.3,
        "B1": randn(d_h, r) * 0.3,
        "A2": randn(r, d_h) * 0.3,
        "B2": randn(d_out, r) * 0.3,
        "x": randn(b, d_in),
        "actions": torch.randint(0, s["bins"], (b, s["dims"]), generator=g),
        "advantage": randn(b) * advantage_std,
    }


def log_prob(p, s):
    scale = HYPER["alpha"] / s["rank"]
    x = p["x"]
    h = torch.relu(F.linear(x, p["W1"], p["b1"]) + scale * (x @ p["A1"].T) @ p["B1"].T)
    z = F.linear(h, p["W2"], p["b2"]) + scale * (h @ p["A2"].T) @ p["B2"].T
    z = z.reshape(s["batch"], s["dims"], s["bins"])
    return F.log_softmax(z, dim=-1).gather(-1, p["actions"].unsqueeze(-1)).squeeze(-1).sum(-1)


def solve_case(g, s, advantage_std, mode, max_grad_norm):
    p = draw_inputs(g, s, advantage_std)
    for k in LORA:
        p[k].requires_grad_(True)
    logp = log_prob(p, s)
    if mode == "ratio_one":
        logp_old = logp.detach().clone()
    else:
        logp_old = logp.detach() + LOGP_OLD_NOISE * torch.randn(s["batch"], generator=g, dtype=F64)
    eps = HYPER["clip_eps"]
    adv = p["advantage"]
    ratio = torch.exp(logp - logp_old)
    loss = -torch.min(ratio * adv, torch.clamp(ratio, 1 - eps, 1 + eps) * adv).mean()
    loss.backward()
    params = [p[k] for k in LORA]
    grads = {k: p[k].grad.detach().clone() for k in LORA}
    grad_norm = torch.nn.utils.clip_grad_norm_(params, max_grad_norm)
    opt = torch.optim.AdamW(params, lr=HYPER["lr"], betas=tuple(HYPER["betas"]), eps=HYPER["adam_eps"],
                            weight_decay=HYPER["weight_decay"])
    # The inputs as they were before the step (the step updates the adapters in place).
    inputs = {k: flat(v) for k, v in p.items()}
    opt.step()
    inputs["logp_old"] = flat(logp_old)
    return {
        "mode": mode,
        "shapes": dict(s),
        "hyper": dict(HYPER, max_grad_norm=max_grad_norm),
        "inputs": inputs,
        "expected": {
            "logp": flat(logp),
            "ratio": flat(ratio),
            "clipped_fraction": ((ratio - 1).abs() > eps).double().mean().item(),
            "loss": loss.item(),
            "grad": {k: flat(grads[k]) for k in LORA},
            "grad_norm_before_clip": grad_norm.item(),
            "after_adamw": {k: flat(p[k]) for k in LORA},
        },
    }


def solve_gae(g, gamma, lam):
    """Truncated GAE as the learner defines it (learner/include/ttvla/learner/gae.h)."""
    rewards = torch.randn(GAE_T, generator=g, dtype=F64) * 0.05
    values = torch.rand(GAE_T + 1, generator=g, dtype=F64)
    delta = rewards + gamma * values[1:] - values[:-1]
    d = delta.tolist()
    adv = [sum((gamma * lam) ** k * d[t + k] for k in range(min(GAE_HORIZON, GAE_T - t))) for t in range(GAE_T)]
    return {"T": GAE_T, "gamma": gamma, "lambda": lam, "horizon": GAE_HORIZON, "rewards": rewards.tolist(),
            "values": values.tolist(), "expected_advantage": adv}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--d-in", type=int, default=12, help="fc1 inputs (default 12)")
    ap.add_argument("--hidden", type=int, default=16, help="fc1 outputs, fc2 inputs (default 16)")
    ap.add_argument("--rank", type=int, default=4, help="LoRA rank of both layers (default 4)")
    ap.add_argument("--batch", type=int, default=8, help="transitions per case (default 8)")
    ap.add_argument("--dims", type=int, default=7, help="action dimensions (default 7)")
    ap.add_argument("--bins", type=int, default=256, help="bins per action dimension (default 256)")
    ap.add_argument("--advantage-std", type=float, default=0.05,
                    help="std of the advantages (default 0.05: progress differences are a few hundredths)")
    ap.add_argument("--seed", type=int, default=20261212, help="torch.Generator seed (default 20261212)")
    ap.add_argument("--out", required=True, help="the reference file to write (JSON)")
    a = ap.parse_args()
    for name in ("d_in", "hidden", "rank", "batch", "dims"):
        if getattr(a, name) < 1:
            sys.exit(f"make-ppo-reference: --{name.replace('_', '-')} must be >= 1, got {getattr(a, name)}")
    if a.bins < 2:
        sys.exit(f"make-ppo-reference: --bins must be >= 2, got {a.bins}")
    if not a.advantage_std > 0:
        sys.exit(f"make-ppo-reference: --advantage-std must be > 0, got {a.advantage_std}")

    shapes = {"d_in": a.d_in, "d_hidden": a.hidden, "dims": a.dims, "bins": a.bins, "rank": a.rank,
              "batch": a.batch}
    g = torch.Generator().manual_seed(a.seed)
    ref = {"format": "ttvla-ppo-reference/1", "seed": a.seed, "made_with": f"torch {torch.__version__}, float64"}
    ref["cases"] = [solve_case(g, shapes, a.advantage_std, mode, max_grad_norm) for mode, max_grad_norm in CASES]
    ref["gae"] = [solve_gae(g, gamma, lam) for gamma, lam in GAE]
    try:
        with open(a.out, "w") as f:
            f.write(json.dumps(ref))
    except OSError as e:
        sys.exit(f"make-ppo-reference: cannot write {a.out}: {e.strerror}")
    print(f"{a.out}: {len(ref['cases'])} cases ({a.d_in} -> {a.hidden} -> {a.dims}x{a.bins}, rank {a.rank}, "
          f"batch {a.batch}, advantage std {a.advantage_std}), {len(ref['gae'])} GAE problems, seed {a.seed}")


if __name__ == "__main__":
    main()
