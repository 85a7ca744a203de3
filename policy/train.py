"""Train a policy (synthetic tasks, not CALVIN).

    python -m policy.train --variant {baseline,corki} --take T [--adaptive] [--close-loop]
                           [--head {per_channel,shared}] --out DIR

Seeded (numpy and torch), CPU, torch.set_num_threads(--threads, default 1), tqdm progress.
One thread by default: on the shared 2-core development machine torch's two-thread kernels ran
7x slower (100 steps: 5 s with one
thread, 37 s with two, load average 3); the default Corki-5 training (2500 steps) took 193 s
at load average 3.5, and reproduced the sweep's validation loss (0.1038) exactly.
Writes DIR/model.pt (config, weights, observation statistics, arguments, loss history).

Batches are windows of W = 12 consecutive frames of training demonstrations. Which frames are
real observations and which are skipped (mask embedding) follows what the variant does at
inference: baseline and Corki-1 observe every frame; Corki-T observes every T-th frame with a
random phase; Corki-ADAP walks the ground truth with adaptive_length (threshold 0.3 scaled
units, gripper binarised) from a random earlier start. Every frame of the window is supervised
(Corki supervises the outputs at masked frames too). Object and goal observations carry fresh
perception noise each batch (policy.sim.OBS_NOISE), as at evaluation. Late-observation condition
(obs_delay d > 0): the observation at frame t is that of frame t - d (the episode's first frame
if earlier), the targets stay those of frame t, as at evaluation.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from policy import data as demos
from policy.model import (PolicyConfig, TrajectoryPolicy, load_checkpoint, loss, parameter_count,
                          save_checkpoint)
from policy.sim import add_perception_noise
from policy.waypoints import adaptive_length

DEFAULT_STEPS = 2500


class WindowSampler:
    """Random training windows (obs, real, cl_obs, cl_flag, target points, target grip)."""

    def __init__(self, ds: demos.DemoSet, cfg: PolicyConfig, rng: np.random.Generator):
        self.ds, self.cfg, self.rng = ds, cfg, rng
        self.obs = ds.observations()
        W = cfg.window
        pos = np.arange(len(ds.episode)) - ds.start[ds.episode]
        self.ep_end = ds.start[ds.episode] + ds.length[ds.episode]      # per frame
        self.ep_begin = ds.start[ds.episode]
        self.starts = np.flatnonzero(pos + W <= ds.length[ds.episode])
        if len(self.starts) == 0:
            raise ValueError(f"no demonstration is as long as the window ({W} frames)")
        self.lengths = None
        if cfg.adaptive:
            thr = cfg.adaptive_threshold_train
            self.lengths = np.array([adaptive_length(ds.points[f, :, :3], ds.grip[f], thr)
                                     for f in range(len(ds.episode))], dtype=int)

    def schedule(self, f):
        """Real-frame flags (W,) and each real frame's previous real frame (W,) (-1: none)."""
        W, cfg = self.cfg.window, self.cfg
        real = np.zeros(W, bool)
        prev = np.full(W, -1)
        if cfg.variant == "baseline" or (cfg.take == 1 and not cfg.adaptive):
            real[:] = True
            return real, prev
        if cfg.adaptive:
            r = max(self.ep_begin[f], f - int(self.rng.integers(0, cfg.n_points)))
            last = -1
            while r < f + W:
                if r >= f:
                    real[r - f] = True
                    prev[r - f] = last
                last = r
                r += int(self.lengths[r])
                if r >= self.ep_end[f]:
                    break
            return real, prev
        phase = int(self.rng.integers(0, cfg.take))
        j = np.arange(W)
        real = (j + phase) % cfg.take == 0
        prev = np.where(real, f + j - cfg.take, -1)
        prev = np.where(prev >= self.ep_begin[f], prev, -1)
        return real, prev

    def batch(self, size):
        W, D = self.cfg.window, self.cfg.obs_dim
        f0 = self.rng.choice(self.starts, size)
        idx = f0[:, None] + np.arange(W)[None]
        real = np.zeros((size, W), bool)
        cl_idx = np.zeros((size, W), int)
        cl_flag = np.zeros((size, W), bool)
        for b, f in enumerate(f0):
            real[b], prev = self.schedule(f)
            if self.cfg.close_loop:
                for j in np.flatnonzero(real[b] & (prev >= 0)):
                    r = f + j
                    if r - prev[j] >= 2 and self.rng.random() < 0.5:
                        cl_idx[b, j] = self.rng.integers(prev[j] + 1, r)
                        cl_flag[b, j] = True
        d = self.cfg.obs_delay
        begin = self.ep_begin[f0][:, None]
        seen = np.maximum(idx - d, begin) if d else idx
        obs = add_perception_noise(self.obs[seen], self.rng)
        cl_seen = np.maximum(cl_idx - d, begin) if d else cl_idx
        cl_obs = add_perception_noise(self.obs[cl_seen], self.rng) if self.cfg.close_loop else None
        return (torch.as_tensor(obs, dtype=torch.float32), torch.as_tensor(real),
                None if cl_obs is None else torch.as_tensor(cl_obs, dtype=torch.float32),
                torch.as_tensor(cl_flag),
                torch.as_tensor(self.ds.points[idx], dtype=torch.float32),
                torch.as_tensor(self.ds.grip[idx], dtype=torch.float32))


def evaluate_loss(model, batches):
    model.eval()
    with torch.no_grad():
        vals = [loss(*model(o, r, c, cf)[:2], p, g)[0].item() for o, r, c, cf, p, g in batches]
    model.train()
    return float(np.mean(vals))


def train(cfg: PolicyConfig, sets: dict, steps=DEFAULT_STEPS, batch=64, lr=2e-3, seed=0,
          threads=1, progress=True, eval_every=250):
    """Train and return (model, history). sets: {"train": DemoSet, "val": DemoSet (optional)}."""
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    sampler = WindowSampler(sets["train"], cfg, rng)
    model = TrajectoryPolicy(cfg, sampler.obs.mean(0), sampler.obs.std(0))
    val_sampler = WindowSampler(sets.get("val", sets["train"]), cfg, np.random.default_rng(seed + 1))
    val_batches = [val_sampler.batch(batch) for _ in range(4)]
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.05)
    history = {"step": [], "train": [], "val": [], "val_initial": evaluate_loss(model, val_batches)}
    running = None
    bar = tqdm(range(steps), disable=not progress, desc=cfg.name, mininterval=2.0)
    t = time.perf_counter()
    for step in bar:
        o, r, c, cf, p, g = sampler.batch(batch)
        total, pose, grip = loss(*model(o, r, c, cf)[:2], p, g)
        opt.zero_grad()
        total.backward()
        nn_utils_clip(model)
        opt.step()
        sched.step()
        running = total.item() if running is None else 0.98 * running + 0.02 * total.item()
        if (step + 1) % eval_every == 0 or step + 1 == steps:
            history["step"].append(step + 1)
            history["train"].append(running)
            history["val"].append(evaluate_loss(model, val_batches))
            bar.set_postfix(train=f"{running:.4f}", val=f"{history['val'][-1]:.4f}")
    history["seconds"] = time.perf_counter() - t
    model.eval()
    return model, history


def nn_utils_clip(model):
    torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)


def config_from_args(args) -> PolicyConfig:
    take = 1 if args.variant == "baseline" else args.take
    return PolicyConfig(variant=args.variant, head=args.head, take=take, adaptive=args.adaptive,
                        obs_delay=args.obs_delay,
                        close_loop=args.close_loop, hidden=args.hidden, layers=args.layers,
                        token_dim=args.token_dim, head_hidden=args.head_hidden)


def load_sets(path, data_seed, per_family=None):
    if path and Path(path).exists():
        return demos.load(path)
    counts = None
    if per_family:
        counts = {"train": per_family, "val": max(1, per_family // 10), "test": 0, "unseen": 0}
    sets = demos.generate(data_seed, counts)
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        demos.save(path, sets, data_seed)
    return sets


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--variant", choices=("baseline", "corki"), required=True)
    ap.add_argument("--take", type=int, default=5, help="steps executed per inference (corki)")
    ap.add_argument("--head", choices=("per_channel", "shared"), default="per_channel",
                    help="baseline only: Corki-1's per-channel heads (default) or one shared "
                         "head (the head ablation)")
    ap.add_argument("--adaptive", action="store_true", help="Corki-ADAP")
    ap.add_argument("--close-loop", action="store_true", help="close-loop feature (Sec. 3.4)")
    ap.add_argument("--obs-delay", type=int, default=0,
                    help="late-observation condition: frames an observation takes to arrive")
    ap.add_argument("--out", required=True, help="output directory (model.pt, history.json)")
    ap.add_argument("--data", default=None, help="demos .npz (generated and saved if missing)")
    ap.add_argument("--data-seed", type=int, default=0)
    ap.add_argument("--per-family", type=int, default=None, help="fewer demos (quick runs)")
    ap.add_argument("--steps", type=int, default=DEFAULT_STEPS)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (see module docstring)")
    ap.add_argument("--hidden", type=int, default=128)
    ap.add_argument("--layers", type=int, default=2)
    ap.add_argument("--token-dim", type=int, default=64)
    ap.add_argument("--head-hidden", type=int, default=128)
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    if args.variant == "baseline" and (args.adaptive or args.close_loop or args.take not in (1, 5)):
        ap.error("the baseline takes 1 step per inference: no --take, --adaptive, --close-loop")
    if args.variant != "baseline" and args.head != "per_channel":
        ap.error("--head shared is the baseline's head ablation")
    cfg = config_from_args(args)
    print(f"{cfg.name}: seed {args.seed}, data seed {args.data_seed} (synthetic tasks, not CALVIN)")
    try:
        sets = load_sets(args.data, args.data_seed, args.per_family)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}")
    model, history = train(cfg, sets, steps=args.steps, batch=args.batch, lr=args.lr,
                           seed=args.seed, threads=args.threads, progress=not args.quiet)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    save_checkpoint(out / "model.pt", model, args=vars(args), history=history,
                    data_seed=args.data_seed)
    load_checkpoint(out / "model.pt")          # refuse to leave a checkpoint that cannot load
    (out / "history.json").write_text(json.dumps(history, indent=1))
    print(f"{cfg.name} ({parameter_count(model)} parameters): val loss "
          f"{history['val_initial']:.4f} -> {history['val'][-1]:.4f} "
          f"in {history['seconds']:.0f} s; wrote {out / 'model.pt'}")


if __name__ == "__main__":
    main()
