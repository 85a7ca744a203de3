"""`make bench` (golden part): terms() throughput against a Pinocchio loop over the same states.

Writes the "Golden model throughput" section of docs/RESULTS.md. Not a test: timings depend on
the machine and its load.
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from golden.referee import PinocchioReferee
from golden.report import write_section
from golden.robot import load_robot
from golden.tsctc import terms


def rate(fn, states, min_time=1.0):
    """States per second of fn(), repeated until min_time has passed (best of the repeats)."""
    best, spent = np.inf, 0.0
    while spent < min_time:
        start = time.perf_counter()
        fn()
        took = time.perf_counter() - start
        best, spent = min(best, took), spent + took
    return states / best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="panda")
    ap.add_argument("--batch", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    robot = load_robot(args.robot)
    rng = np.random.default_rng(args.seed)
    print(f"seed={args.seed} robot={robot.name} batch={args.batch}")
    q, dq = robot.random_states(args.batch, rng)
    ref = PinocchioReferee(robot)

    def pin_loop(count):
        for b in range(count):
            ref.state(q[b], dq[b])

    def pin_loop_full(count):
        for b in range(count):
            s = ref.state(q[b], dq[b])
            Minv = np.linalg.inv(s["M"])
            lam = np.linalg.inv(s["J"] @ Minv @ s["J"].T)
            lam @ (s["J"] @ Minv @ s["h"] - s["dJdq"])

    loop_n = min(args.batch, 2000)
    rows = {
        "golden terms(), batch 1": rate(lambda: terms(robot, q[0], dq[0]), 1),
        f"golden terms(), batch {args.batch}": rate(lambda: terms(robot, q, dq), args.batch, 3.0),
        "Pinocchio loop: FK, J, dJdq, M (crba), h (nle)": rate(lambda: pin_loop(loop_n), loop_n),
        "Pinocchio loop + NumPy Lambda, hx per state": rate(lambda: pin_loop_full(loop_n), loop_n),
    }
    threads = os.environ.get("OMP_NUM_THREADS", "default")
    lines = ["| what | states/s | us/state |", "|---|---|---|"]
    lines += [f"| {k} | {v:,.0f} | {1e6 / v:.1f} |" for k, v in rows.items()]
    batched = rows[f"golden terms(), batch {args.batch}"]
    body = (f"Command: `make bench` (`python -m golden.bench --robot {robot.name} --batch "
            f"{args.batch} --seed {args.seed}`), {platform.machine()}, {os.cpu_count()} cores, "
            f"BLAS threads {threads}. All terms of SPEC §2 (p, R, J, dx, dJdq, M, h, Lambda, hx) "
            f"unless the row says otherwise; the Pinocchio loop runs over the first {loop_n} of "
            "the same seeded states.\n\n" + "\n".join(lines) +
            f"\n\nBatched golden vs the Pinocchio loop (which omits Lambda and hx): "
            f"{batched / rows['Pinocchio loop: FK, J, dJdq, M (crba), h (nle)']:.2f}x per state.")
    write_section("Golden model throughput (`make bench`)", body)
    print(body)


if __name__ == "__main__":
    main()
