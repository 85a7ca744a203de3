"""Policy inference latency on CPU (synthetic tasks, not CALVIN): `make bench` runs it.

    python -m policy.bench [--calls 500] [--threads 1,2] [--no-write]

Times one model call (batch 1, a full 12-frame window, torch.no_grad, eval mode) of the default
per-frame baseline (per-channel heads), its one-head ablation and the default Corki head,
after a warm-up, as minimum, median and 95th
percentile over --calls calls; and adaptive_length on a 9-point prediction. The weights do not change the
cost, so freshly initialised default models are timed (the sweep's checkpoints have the same
shapes). Prints the table and writes it into the policy section of docs/RESULTS.md.
"""
from __future__ import annotations

import argparse
import datetime
import os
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
    return float(np.min(ts)) * 1e3, float(np.median(ts)) * 1e3, float(np.percentile(ts, 95)) * 1e3


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--calls", type=int, default=500)
    ap.add_argument("--threads", default="1,2", help="torch thread counts to time")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    rows = []
    threads = [int(t) for t in str(args.threads).split(",")]
    for th in threads:
        torch.set_num_threads(th)
        for cfg in (PolicyConfig(variant="baseline", take=1),
                    PolicyConfig(variant="baseline", head="shared", take=1),
                    PolicyConfig(variant="corki", take=5),
                    PolicyConfig(variant="corki", take=5, close_loop=True)):
            model = TrajectoryPolicy(cfg).eval()
            obs = torch.as_tensor(rng.normal(size=(1, cfg.window, cfg.obs_dim)),
                                  dtype=torch.float32)
            real = torch.ones(1, cfg.window, dtype=torch.bool)
            real[0, ::2] = False

            def call():
                with torch.no_grad():
                    model(obs, real)
            lo, med, p95 = time_calls(call, args.calls)
            n_par = sum(p.numel() for p in model.parameters())
            rows.append(f"| {cfg.name} model call | {th} | {n_par} | {lo:.3f} | {med:.3f} | "
                        f"{p95:.3f} |")
    pts = np.cumsum(rng.normal(0.5, 0.2, (9, 3)), axis=0)
    grip = np.ones(9)
    lo, med, p95 = time_calls(lambda: adaptive_length(pts, grip, 0.5), args.calls)
    rows.append(f"| adaptive_length (NumPy, 9 points) | - | - | {lo:.3f} | {med:.3f} | {p95:.3f} |")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    text = "\n".join([
        f"Policy inference on CPU, batch 1, 12-frame window, {args.calls} calls "
        f"({platform.machine()}, {os.cpu_count()} cores, 1-min load average {load:.1f} at the "
        f"end: other jobs shared the machine; torch {torch.__version__}), "
        f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC. "
        "Command: `make bench` (`python -m policy.bench`). Target: <= 2 ms per call. "
        "Synthetic tasks, not CALVIN (the cost does not depend on the task).", "",
        "| what | torch threads | parameters | min ms / call | median ms / call | p95 ms / call |",
        "|---|---|---|---|---|---|", *rows, "",
        "The minimum is the cost without interference from other processes; the median and "
        "95th percentile include it."])
    print(text)
    if not args.no_write:
        update_results("policy-bench", text)


if __name__ == "__main__":
    main()
