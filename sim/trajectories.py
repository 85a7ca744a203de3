"""Hand-written trajectories for the closed loop, as docs/TRAJECTORY.md segments.

    python -m sim.trajectories circle --robot panda [--q0 Q0,...] [--radius 0.05]
        [--period 2.4] [--turns 1] [--segment 0.3] [--plane yz] --out SEG.npz

A circle of `radius` starting at the end-effector pose of q0 (default: the robot's q_home;
a warning if that pose is near-singular, as a UR arm's q_home is), so that the episode starts
on it, traversed `turns` times at one turn per `period` seconds,
orientation held. The angle along the circle follows a smooth ramp (zero speed and
acceleration at both ends, a quintic blend over RAMP of the time), so the arm starts and ends
at rest rather than with a step in the desired velocity. Each `segment` seconds become one
segment (the policy's segments span <= 0.3 s): the Hermite cubic through the circle's
position and velocity at both ends, so segments join with continuous velocity.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

RAMP = 0.25          # fraction of the whole time spent speeding up (and as much slowing down)
PLANES = {"xy": (0, 1), "yz": (1, 2), "xz": (0, 2)}


def smooth_phase(t, total):
    """(phase in [0, 1], its rate in 1/s) at times t for a motion of `total` s: constant rate
    in the middle, a quintic speed-up and slow-down (continuous acceleration) over RAMP *
    total at each end."""
    x = np.clip(np.asarray(t, float) / total, 0.0, 1.0)
    r = RAMP
    v = 1.0 / (1.0 - r)                                   # cruise rate (phase per unit time)

    def up(y):                                            # phase covered after y in [0, r]
        s = y / r
        return v * r * (s ** 3 - 0.5 * s ** 4), v * (3 * s ** 2 - 2 * s ** 3)
    (a, da), (b, db) = up(np.minimum(x, r)), up(np.minimum(1.0 - x, r))
    phase = np.where(x < r, a, np.where(x > 1 - r, 1.0 - b, up(r)[0] + v * (x - r)))
    rate = np.where(x < r, da, np.where(x > 1 - r, db, v))
    return phase, rate / total


def hermite_segment(t0, duration, p0, v0, p1, v1, R0):
    """The segment whose position cubic starts at p0 with velocity v0 and ends at p1 with v1
    (m, m/s), orientation R0 held: consecutive segments join with continuous velocity."""
    from golden.trajectory import Segment
    T, d = duration, np.asarray(p1, float) - p0
    c1, c2 = v0 * T, 3 * d - 2 * v0 * T - v1 * T
    c3 = -2 * d + v0 * T + v1 * T
    return Segment(t0=t0, duration=T, p0=np.asarray(p0, float), R0=R0,
                   pos=np.stack([np.zeros(3), c1, c2, c3], axis=1), axis=np.array([0, 0, 1.0]),
                   angle=np.zeros(4))


def circle(robot, q0=None, radius=0.05, period=2.4, turns=1.0, segment=0.3, plane="yz"):
    """Segments of the circle (module docstring) -> list of golden.trajectory.Segment."""
    from golden.tsctc import pose
    if plane not in PLANES:
        raise ValueError(f"plane must be one of {sorted(PLANES)}, got {plane!r}")
    for name, v in (("radius", radius), ("period", period), ("turns", turns),
                    ("segment", segment)):
        if not np.isfinite(v) or v <= 0:
            raise ValueError(f"{name} must be finite and > 0, got {v}")
    q0 = robot.q_home if q0 is None else np.asarray(q0, float)
    start_p, start_R = pose(robot, q0)
    total = period * turns
    a, b = PLANES[plane]

    def at(t):                                            # position, velocity at time t
        phase, rate = smooth_phase(t, total)
        phi, dphi = 2 * np.pi * turns * phase, 2 * np.pi * turns * rate
        p, v = start_p.copy(), np.zeros(3)
        p[a] += radius * np.sin(phi)                      # starts at the start pose, at rest
        p[b] += radius * (1 - np.cos(phi))
        v[a], v[b] = radius * np.cos(phi) * dphi, radius * np.sin(phi) * dphi
        return p, v

    count = max(int(np.ceil(total / segment - 1e-9)), 1)
    out = []
    for k in range(count):
        t0, t1 = k * total / count, (k + 1) * total / count
        out.append(hermite_segment(t0, t1 - t0, *at(t0), *at(t1), start_R))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim.trajectories", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("shape", choices=["circle"])
    ap.add_argument("--robot", default="panda")
    ap.add_argument("--ee-frame")
    ap.add_argument("--q0")
    ap.add_argument("--radius", type=float, default=0.05)
    ap.add_argument("--period", type=float, default=2.4)
    ap.add_argument("--turns", type=float, default=1.0)
    ap.add_argument("--segment", type=float, default=0.3)
    ap.add_argument("--plane", default="yz", choices=sorted(PLANES))
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    from golden.robot import load_robot
    from golden.trajectory import save_segments
    from sim.closed_loop import start_angles
    try:
        robot = load_robot(args.robot, args.ee_frame)
        q0 = None if args.q0 is None else start_angles(args.q0, robot)
        segs = circle(robot, q0, args.radius, args.period, args.turns, args.segment, args.plane)
    except ValueError as exc:
        print(f"sim.trajectories: error: {exc}", file=sys.stderr)
        return 2
    save_segments(args.out, segs)
    print(f"{len(segs)} segments, {segs[-1].t_end:.3f} s, wrote {args.out}")
    sigma = start_conditioning(robot, robot.q_home if q0 is None else q0)
    from golden.numerics import SIGMA_OK
    if sigma < SIGMA_OK:
        print(f"sim.trajectories: warning: the circle starts at a near-singular pose of "
              f"{robot.name} (sigma_min(J) = {sigma:.2g} < {SIGMA_OK}"
              f"{', its q_home' if q0 is None else ''}): torques may clamp and tracking "
              f"suffer; give --q0", file=sys.stderr)
    return 0


def start_conditioning(robot, q0) -> float:
    """sigma_min of the end-effector Jacobian at q0 (SPEC §4's torque bound holds where it is
    >= golden.numerics.SIGMA_OK)."""
    from golden.tsctc import terms
    J = terms(robot, q0, np.zeros_like(q0), damping=0.01).J     # J alone; damping: any pose
    return float(np.linalg.svd(J, compute_uv=False).min())


if __name__ == "__main__":
    sys.exit(main())
