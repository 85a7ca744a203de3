"""Policy inference latency on CPU (synthetic tasks, not CALVIN): `make bench` runs it.

    python -m policy.bench [--calls 500] [--threads 2] [--no-write]

Times one model call (batch 1, a full 12-frame window, torch.no_grad, eval mode) of the default
per-frame baseline and the default Corki head, after a warm-up, as median and 95th percentile
over --calls calls; and adaptive_length on a 9-point prediction. The weights do not change the
cost, so freshly initialised default models are timed (the sweep's checkpoints have the same
shapes). Prints the table and writes it into the policy section of docs/RESULTS.md.
"""
from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import torch

from policy.model import PolicyConfig, TrajectoryPolicy
from policy.report import update_results
from policy.waypoints import adaptive_length


def time_calls(fn, calls):
    for _ in range(20):
        fn()
    ts = np.empty(calls)
    for i in range(calls):
        t = time.perf_counter()
        fn()
        ts[i] = time.perf_counter() - t
    return float(np.median(ts)) * 1e3, float(np.percentile(ts, 95)) * 1e3


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--calls", type=int, default=500)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    rows = []
    for cfg in (PolicyConfig(variant="baseline", take=1), PolicyConfig(variant="corki", take=5),
                PolicyConfig(variant="corki", take=5, close_loop=True)):
        model = TrajectoryPolicy(cfg).eval()
        obs = torch.as_tensor(rng.normal(size=(1, cfg.window, cfg.obs_dim)), dtype=torch.float32)
        real = torch.ones(1, cfg.window, dtype=torch.bool)
        real[0, ::2] = False

        def call():
            with torch.no_grad():
                model(obs, real)
        med, p95 = time_calls(call, args.calls)
        n_par = sum(p.numel() for p in model.parameters())
        rows.append(f"| {cfg.name} model call | {n_par} | {med:.3f} | {p95:.3f} |")
    pts = np.cumsum(rng.normal(0.5, 0.2, (9, 3)), axis=0)
    grip = np.ones(9)
    med, p95 = time_calls(lambda: adaptive_length(pts, grip, 0.5), args.calls)
    rows.append(f"| adaptive_length (NumPy, 9 points) | - | {med:.3f} | {p95:.3f} |")
    text = "\n".join([
        f"Policy inference on CPU, batch 1, 12-frame window, {args.threads} torch threads, "
        f"{args.calls} calls ({platform.processor() or platform.machine()}; "
        f"torch {torch.__version__}). Command: `make bench` (`python -m policy.bench`). "
        "Target: <= 2 ms per call.", "",
        "| what | parameters | median ms / call | p95 ms / call |", "|---|---|---|---|", *rows])
    print(text)
    if not args.no_write:
        update_results("policy-bench", text)


if __name__ == "__main__":
    main()
