"""Corki-ADAP: adaptive trajectory length by waypoints (paper Sec. 3.3, Algorithm 1).

`adaptive_length(points, gripper, threshold) -> int`

    points     (N, 3) cumulative end-effector displacements after steps 1..N; the start A is
               the origin
    gripper    (N,) open / closed state after each step: CALVIN's +1 / -1, or 1 / 0, or
               open probabilities (> 0.5 is open). Predictions are binarised here, which
               Corki's training-time search did not do.
    threshold  distance d, in the units of `points` (scaled rel-action units: 0.5 = 1 cm)

Returns the number of steps to execute, 1..N. For each candidate end point P = point j,
j = 1..N-1 (1-based), in order:
  - gripper: if the state after step j differs from the state after step j+1, end at j (the
    robot re-observes before the gripper acts);
  - curvature: for every intermediate point p = point k, k < j: if the angle at A between A->p
    and A->P, or the angle at P between P->A and P->p, exceeds 90 degrees, or the distance of p
    to the line AP exceeds d, end at j.
If no candidate ends it, the whole trajectory (N steps) is taken.

The tests are done without square roots or divisions, with A at the origin, u = p, c = P:
    angle at A > 90   <=>  u.c < 0
    angle at P > 90   <=>  (A - P).(p - P) < 0  <=>  u.c > c.c
    dist(p, AP) > d   <=>  |u|^2 |c|^2 - (u.c)^2 > d^2 |c|^2
A candidate with |c| = 0 (the trajectory came back to its start) has no line; there the
distance of p to A is compared with d (|u|^2 > d^2).

FLOPs (`flop_count`): per point |u|^2 (3 mult + 2 add = 5); per candidate j c.c is that of its
point, d^2 |c|^2 (1); per pair (k < j) u.c (5), (u.c)^2 (1), |u|^2 |c|^2 (1), subtraction (1),
and three comparisons (counted as 1 FLOP each: 3); the gripper checks are N - 1 comparisons.
For N = 9: 9*5 + 8*1 + 28*11 + 8 = 369 worst case (all pairs of the 8 candidates,
28 = 0+1+...+7), under the paper's "< 500"; an early end costs less. The implementation below is
vectorised NumPy that computes all pairs at once (simpler and as fast in Python); the count is
that of the sequential algorithm, which is what a robot's controller would run.
"""
from __future__ import annotations

import numpy as np


def flop_count(n: int = 9) -> int:
    """Worst-case FLOPs of the sequential Algorithm 1 on n points (module docstring)."""
    candidates = n - 1
    pairs = candidates * (candidates - 1) // 2
    return 5 * n + candidates * 1 + pairs * 11 + candidates


def _validate(points, gripper, threshold):
    points = np.asarray(points, dtype=float)
    gripper = np.asarray(gripper, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] < 1:
        raise ValueError(f"adaptive_length: points must be (N, 3) with N >= 1, got {points.shape}")
    if gripper.shape != (points.shape[0],):
        raise ValueError(f"adaptive_length: gripper must be ({points.shape[0]},), got {gripper.shape}")
    if not (np.all(np.isfinite(points)) and np.all(np.isfinite(gripper))):
        raise ValueError("adaptive_length: points and gripper must be finite")
    if not (np.isfinite(threshold) and threshold > 0):
        raise ValueError(f"adaptive_length: threshold must be a positive distance, got {threshold}")
    return points, gripper


def adaptive_length(points, gripper, threshold) -> int:
    """Steps to execute (1..N) of a predicted trajectory (module docstring)."""
    points, gripper = _validate(points, gripper, threshold)
    n = points.shape[0]
    if n == 1:
        return 1
    state = gripper > (0.0 if np.any(gripper < 0) else 0.5)       # +-1, or 0/1 / probabilities
    uu = np.einsum("ki,ki->k", points, points)                     # |u|^2 per point
    uc = points @ points.T                                          # [k, j] = u_k . c_j
    cc = uu                                                         # |c_j|^2
    d2 = float(threshold) ** 2
    k_idx, j_idx = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    before = k_idx < j_idx                                          # intermediate points of j
    line = cc[None, :] > 0.0
    violate = np.where(
        line,
        (uc < 0.0) | (uc > cc[None, :]) | (uu[:, None] * cc[None, :] - uc ** 2 > d2 * cc[None, :]),
        uu[:, None] > d2)
    curve_end = np.any(violate & before, axis=0)                    # (n,) per candidate j
    grip_end = np.zeros(n, bool)
    grip_end[:-1] = state[:-1] != state[1:]
    end = (curve_end | grip_end)[:-1]                               # candidates 1..N-1
    hits = np.flatnonzero(end)
    return int(hits[0] + 1) if hits.size else n


def adaptive_lengths(points, gripper, threshold):
    """Batched convenience: points (B, N, 3), gripper (B, N) -> (B,) int."""
    return np.array([adaptive_length(p, g, threshold) for p, g in zip(points, gripper)], dtype=int)
