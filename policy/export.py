"""Export a rollout's trajectory segments in the golden.trajectory format (synthetic tasks).

    python -m policy.export --checkpoint RUN/model.pt [--split test] [--episode 0] --out FILE.npz

Rolls one demonstration's task out in closed loop (policy.evaluate.rollout) and turns each
inference's executed part into one golden.trajectory.Segment in physical units: t0 = start step /
30 Hz (s), duration = executed steps / 30 Hz, p0 / R0 = the tool pose at the inference, and the
cubic fitted (golden.trajectory.fit_segment) through the executed poses at 1/30 s spacing.
A Corki prediction is a cubic per channel, so the fit reproduces it closely (the residual is
printed and returned: what clipping and the re-anchoring at the start pose cost). The file is
written with golden.trajectory.save_segments, the format the closed-loop simulation and the RTL
trajectory unit read.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from golden.trajectory import fit_segment, load_segments, save_segments
from policy.actions import DT
from policy.evaluate import rollout
from policy.model import load_checkpoint


def segments_of(rollout_segments):
    """Segments and fit residuals (max position error m, max rotation error rad) of one scene."""
    segments, pos_err, rot_err = [], 0.0, 0.0
    for t_step, p0, R0, poses, rots in rollout_segments:
        n = len(poses)
        if n == 0:
            continue
        times = np.arange(1, n + 1) * DT
        seg = fit_segment(t_step * DT, n * DT, p0, R0, times, np.array(poses), np.array(rots))
        sp = seg.evaluate(seg.t0 + times)
        pos_err = max(pos_err, float(np.max(np.linalg.norm(sp.p - np.array(poses), axis=1))))
        cos = (np.trace(np.swapaxes(sp.R, 1, 2) @ np.array(rots), axis1=1, axis2=2) - 1) / 2
        rot_err = max(rot_err, float(np.max(np.arccos(np.clip(cos, -1, 1)))))
        segments.append(seg)
    return segments, pos_err, rot_err


def export(model, ds, episode: int, seed: int = 0):
    """(segments, rollout, pos residual m, rot residual rad) for demo `episode` of `ds`."""
    idx = np.array([episode])
    r = rollout(model, [ds.tasks(idx)], ds.init_p[idx], ds.init_R[idx], seed=seed,
                record_segments=True)
    segs, pe, re = segments_of(r.segments[0])
    return segs, r, pe, re


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--data", default="runs/policy/sweep/demos.npz",
                    help="demos .npz (generated from --data-seed and saved there if missing)")
    ap.add_argument("--data-seed", type=int, default=0)
    ap.add_argument("--split", default="test", choices=("train", "val", "test", "unseen"))
    ap.add_argument("--episode", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    from policy.train import load_sets
    try:
        model, _ = load_checkpoint(args.checkpoint)
        sets = load_sets(args.data, args.data_seed)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}")
    if args.split not in sets:
        raise SystemExit(f"error: {args.data} has no {args.split} split")
    ds = sets[args.split]
    if not 0 <= args.episode < ds.n_episodes:
        raise SystemExit(f"episode must be in 0..{ds.n_episodes - 1}")
    segs, r, pe, re = export(model, ds, args.episode, args.seed)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    save_segments(args.out, segs)
    back = load_segments(args.out)
    same = all(np.array_equal(a.to_array(), b.to_array()) for a, b in zip(segs, back))
    print(f"{model.cfg.name}, {args.split} episode {args.episode} (synthetic tasks, not CALVIN): "
          f"{'success' if r.success[0] else 'failure'} in {r.steps[0]} steps, {len(segs)} segments "
          f"({segs[-1].t_end:.3f} s); fit residual {pe * 1e3:.3f} mm / {re:.2e} rad; "
          f"wrote {args.out} (re-read {'identical' if same else 'DIFFERENT'})")


if __name__ == "__main__":
    main()
