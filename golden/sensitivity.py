"""Mass-matrix sensitivity (paper Sec. 4.3) and the per-joint impact factors of the approximation gate.

`python -m golden.sensitivity [--robot panda]` (= `make sensitivity`) moves each joint by
0.1 / 0.3 / 0.5 rad from the home pose and reports how much M's entries change, writes
docs/SENSITIVITY.md, docs/figures/mass_matrix_sensitivity.png and the impact factors as
docs/data/impact_factors_<robot>.json.

Impact factor of joint j for matrix X (J, M, Lambda, hx): the median over seeded random states
within limits of ||dX/dq_j||_F / ||X||_F, in 1/rad, by central differences. The gate's score
sum_j w_j |dq_j| is then a first-order estimate of X's relative change since its last update,
which is what a threshold such as the paper's 40 % is compared with. `impact_factors(robot)`
recomputes them from the robot model, so the gate's constants come from the URDF like every other.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from golden.robot import Robot, load_robot
from golden.tsctc import terms

DOCS = Path(__file__).resolve().parent.parent / "docs"
STEPS = (0.1, 0.3, 0.5)
GATED = ("J", "M", "Lambda", "hx")
PAPER = "joint 2: 0.17 abs (15.4 %) at 0.1 rad, 45.2 % at 0.5 rad; joints 1, 7 ~ 0; joints 5, 6 <= 0.1"


def home_pose(robot: Robot) -> np.ndarray:
    """The paper's Panda home pose when the robot is the 7-DoF Panda, else mid-range."""
    if robot.n == 7 and robot.name == "panda":
        return np.array([0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4])
    return robot.q_home


def mass_matrix_changes(robot: Robot, q0=None, steps=STEPS) -> dict:
    """Per joint and step: max |dM_ij|, dM relative to that entry, and max|dM| / max|M|."""
    q0 = home_pose(robot) if q0 is None else q0
    zero = np.zeros(robot.n)
    M0 = terms(robot, q0, zero).M
    out = {"abs": np.zeros((robot.n, len(steps))), "rel_entry": np.zeros((robot.n, len(steps))),
           "rel_norm": np.zeros((robot.n, len(steps)))}
    for j in range(robot.n):
        for k, step in enumerate(steps):
            q = q0.copy()
            q[j] += step
            dM = np.abs(terms(robot, q, zero).M - M0)
            at = np.unravel_index(dM.argmax(), dM.shape)
            out["abs"][j, k] = dM.max()
            out["rel_entry"][j, k] = dM.max() / abs(M0[at])
            out["rel_norm"][j, k] = dM.max() / np.abs(M0).max()
    return out


def impact_factors(robot: Robot, states: int = 256, seed: int = 0, step: float = 1e-5) -> dict:
    """Median relative sensitivity ||dX/dq_j|| / ||X|| (1/rad) per gated matrix X and joint j."""
    rng = np.random.default_rng(seed)
    q, _ = robot.random_states(states, rng)
    zero = np.zeros_like(q)
    base = terms(robot, q, zero)
    factors = {}
    for name in GATED:
        norm = np.linalg.norm(getattr(base, name).reshape(states, -1), axis=1)
        per_joint = []
        for j in range(robot.n):
            dq = np.zeros(robot.n)
            dq[j] = step
            ahead = getattr(terms(robot, q + dq, zero), name)
            back = getattr(terms(robot, q - dq, zero), name)
            deriv = np.linalg.norm((ahead - back).reshape(states, -1), axis=1) / (2 * step)
            per_joint.append(float(np.median(deriv / norm)))
        factors[name] = per_joint
    return factors


def _table(changes, key, fmt):
    rows = ["| joint | " + " | ".join(f"{s} rad" for s in STEPS) + " |",
            "|---|" + "---|" * len(STEPS)]
    for j, row in enumerate(changes[key]):
        rows.append(f"| {j + 1} | " + " | ".join(fmt.format(v) for v in row) + " |")
    return "\n".join(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="panda")
    args = ap.parse_args(argv)
    robot = load_robot(args.robot)
    changes = mass_matrix_changes(robot)
    factors = impact_factors(robot)

    (DOCS / "data").mkdir(parents=True, exist_ok=True)
    (DOCS / "figures").mkdir(parents=True, exist_ok=True)
    data_path = DOCS / "data" / f"impact_factors_{robot.name}.json"
    data_path.write_text(json.dumps({"robot": robot.name, "joints": list(robot.joint_names),
                                     "unit": "1/rad", "states": 256, "seed": 0,
                                     "factors": factors}, indent=2) + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    x = np.arange(robot.n)
    for k, step in enumerate(STEPS):
        axes[0].bar(x + (k - 1) * 0.27, changes["abs"][:, k], 0.27, label=f"{step} rad")
        axes[1].bar(x + (k - 1) * 0.27, 100 * changes["rel_norm"][:, k], 0.27, label=f"{step} rad")
    if robot.name == "panda":           # the paper's one quoted point, for scale
        axes[0].plot([1 - 0.27], [0.17], "k*", markersize=10, label="paper, J2 0.1 rad")
    for ax, label in zip(axes, ["max |dM_ij| (kg m^2)", "max |dM_ij| / max |M_ij| (%)"]):
        ax.set_xticks(x, [f"J{j + 1}" for j in x])
        ax.set_ylabel(label)
        ax.legend()
    fig.suptitle(f"{robot.name}: mass-matrix change when one joint moves from home")
    fig.tight_layout()
    fig.savefig(DOCS / "figures" / "mass_matrix_sensitivity.png", dpi=110)

    q0 = np.array2string(home_pose(robot), precision=4, separator=", ")
    factor_rows = ["| matrix | " + " | ".join(f"J{j + 1}" for j in range(robot.n)) + " |",
                   "|---|" + "---|" * robot.n]
    factor_rows += [f"| {name} | " + " | ".join(f"{v:.3f}" for v in factors[name]) + " |"
                    for name in GATED]
    text = f"""# Mass-matrix sensitivity and impact factors

Generated by `make sensitivity` (`python -m golden.sensitivity --robot {robot.name}`); do not edit.

Robot `{robot.name}` from its URDF (example-robot-data), home pose q0 = {q0}. Each joint alone
is moved by 0.1 / 0.3 / 0.5 rad and M = M(q0 + step e_j) is compared with M(q0).

Paper (Sec. 4.3, their Panda model): {PAPER}.

## Largest absolute change of an entry, max_ij |dM_ij| (kg m^2)

{_table(changes, "abs", "{:.3f}")}

## That change relative to the entry it occurs in, |dM_ij| / |M0_ij|

{_table(changes, "rel_entry", "{:.1%}")}

## Normwise relative change, max_ij |dM_ij| / max_ij |M0_ij|

{_table(changes, "rel_norm", "{:.1%}")}

![mass-matrix sensitivity](figures/mass_matrix_sensitivity.png)

Reading: the pattern of the paper holds on the example-robot-data Panda: joint 1 leaves M
unchanged (exactly: M does not depend on q1), joint 7 changes it by < 0.01, the middle joints
2-4 dominate. The magnitudes differ from the paper's: its 0.17 for joint 2 at 0.1 rad is about
twice this model's, and here joint 4 (not 2) changes M most; joint 6 reaches 0.12 at 0.5 rad
(paper: <= 0.1). The URDF's inertial parameters are not the ones the paper used, so the
figures are this URDF's, not a reproduction of theirs. The relative change of an entry is large
for entries near zero (joints 3 and 5), which is why the gate uses normwise scores.

## Impact factors (median ||dX/dq_j||_F / ||X||_F over 256 random states, 1/rad)

{chr(10).join(factor_rows)}

Saved as `docs/data/{data_path.name}`; `golden.sensitivity.impact_factors(robot)` recomputes them.
J is in world axes, so the base joint rotates it (large J factor for joint 1) while it leaves M
unchanged: each matrix needs its own factors, as the paper's gate has.
"""
    (DOCS / "SENSITIVITY.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
