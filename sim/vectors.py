"""Test vectors from the bit-accurate model: every stream field of every link, per state.

`link_fields(out)` merges the model's unit traces (golden.fixed.dataflow.top.run_dataflow(...)
["units"]) into {link: {field: (B,) int64}}, i.e. the value every stream word carries for each
link; unit testbenches drive a unit's input fields from it and compare its output fields.
"""
import re
from pathlib import Path

import numpy as np


def link_fields(out):
    n = out["q_clamped"].shape[1]
    per = {i: {"q": out["q_clamped"][:, i], "dq": out["dq_clamped"][:, i],
               "s": out["s"][:, i], "c": out["c"][:, i]} for i in range(n)}
    for name, (ins, outs) in out["units"].items():
        if name == "end_effector":
            per.setdefault("ee", {}).update(outs[0])
            continue
        order = list(reversed(range(n))) if name == "torque" else list(range(n))
        for k, link in enumerate(order):
            per[link].update(ins[k])
            per[link].update(outs[k])
    return per


def unit_items(out, unit_name, in_fields, out_fields):
    """Items (per state, in the order the unit sees links) as lists of (link, {field: int})."""
    per = link_fields(out)
    n = out["q_clamped"].shape[1]
    B = out["q_clamped"].shape[0]
    if unit_name == "torque":
        order = list(reversed(range(n)))
    elif unit_name == "end_effector":
        order = [n - 1]
    else:
        order = list(range(n))
    ins, exp = [], []
    for b in range(B):
        for link in order:
            src = dict(per[link])
            if unit_name == "end_effector":
                res = per["ee"]
                ins.append((link, {f: int(src[f][b]) for f in in_fields}))
                exp.append((link, {f: int(res[f][b]) if f in res else int(src[f][b])
                                   for f in out_fields}))
            else:
                ins.append((link, {f: int(src[f][b]) for f in in_fields}))
                exp.append((link, {f: int(src[f][b]) for f in out_fields}))
    return ins, exp


def edge_states(robot):
    """Edge cases within limits: every joint at q_min / q_max / mid, zero, +max, -max and
    alternating-sign maximum velocities; and (second value) states beyond the limits."""
    lo, hi, mid, vmax = robot.q_min, robot.q_max, robot.q_home, robot.dq_max
    alt = np.where(np.arange(robot.n) % 2 == 0, 1.0, -1.0)
    qs = [lo, hi, mid, np.where(alt > 0, lo, hi), np.where(alt > 0, hi, lo)]
    dqs = [np.zeros(robot.n), vmax, -vmax, alt * vmax, -alt * vmax]
    q = np.array([a for a in qs for _ in dqs])
    dq = np.array([b for _ in qs for b in dqs])
    beyond_q = np.array([lo - 0.5, hi + 0.5, np.where(alt > 0, lo - 1.0, hi + 1.0),
                         mid, mid, np.full(robot.n, 1e6)])
    beyond_dq = np.array([np.zeros(robot.n), vmax, -vmax, 2 * vmax, -3 * vmax,
                          np.full(robot.n, -1e6)])
    return (q, dq), (beyond_q, beyond_dq)


def pinocchio_outputs(robot, q, dq):
    """The referee's p R dx dJdq h (Pinocchio, golden.referee) stacked over states."""
    from golden.referee import PinocchioReferee
    ref = PinocchioReferee(robot)
    rows = [ref.state(a, b) for a, b in zip(np.atleast_2d(q), np.atleast_2d(dq))]
    return {k: np.stack([r[k] for r in rows]) for k in ("p", "R", "dx", "dJdq", "h")}


def general_arm_urdf(directory) -> Path:
    """Write a Panda variant that is not axis-aligned (joint 3's axis tilted, joint 5's fixed
    rotation not a right angle) to directory/general_arm.urdf; ee frame panda_hand_tcp. It
    exercises the general path where R_rel is computed and sent as nine words."""
    from golden.robot import load_robot
    text = load_robot("panda").urdf.read_text()
    text, n_axis = re.subn(r'(<joint name="panda_joint3".*?<axis xyz=")0 0 1(")',
                           r"\g<1>0 0.6 0.8\g<2>", text, flags=re.S)
    text, n_rpy = re.subn(r'(<joint name="panda_joint5".*?<origin rpy=")[^"]*(")',
                          r"\g<1>1.3 0.2 0\g<2>", text, flags=re.S)
    if (n_axis, n_rpy) != (1, 1):
        raise RuntimeError("panda URDF layout changed: cannot derive the general arm")
    path = Path(directory) / "general_arm.urdf"
    path.write_text(text)
    return path


def light_wrist_urdf(directory, scale=0.02) -> Path:
    """Write a Panda variant with a light wrist (links 5 .. 7 and the hand: mass and inertia
    times `scale`) to directory/light_wrist.urdf; ee frame panda_hand_tcp. It loads like any
    arm, but its mass matrix's smallest eigenvalue is about 1e-4 kg m^2 and J M^-1 J^T reaches
    thousands: the task-space words must be sized from the robot, not from the Panda."""
    from golden.robot import load_robot
    text = load_robot("panda").urdf.read_text()

    def light(m):
        body = m.group(0)
        body = re.sub(r'(<mass value=")([^"]+)(")',
                      lambda g: f"{g.group(1)}{float(g.group(2)) * scale:.9g}{g.group(3)}", body)
        return re.sub(r'(i[xyz]{2}=")([^"]+)(")',
                      lambda g: f"{g.group(1)}{float(g.group(2)) * scale:.9g}{g.group(3)}", body)
    count = 0
    for name in ("panda_link5", "panda_link6", "panda_link7", "panda_hand"):
        text, k = re.subn(rf'<link name="{name}">.*?</link>', light, text, flags=re.S)
        count += k
    if count != 4:
        raise RuntimeError("panda URDF layout changed: cannot derive the light-wrist arm")
    path = Path(directory) / "light_wrist.urdf"
    path.write_text(text)
    return path
