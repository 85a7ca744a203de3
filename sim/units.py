"""Python side of the unit testbenches: model vectors for one unit, cocotb run, result.

    tests, fails = run_unit("pose", "icarus", states=20, seed=7)
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from golden.fixed.dataflow import fixed_constants, quantize_states, run_dataflow
from golden.robot import load_robot
from hw import fields
from sim.build import BUILD, verilog
from sim.runner import run_cocotb
from sim.vectors import unit_items

UNIT_NAMES = ("sincos", "pose", "velocity", "acceleration", "force", "torque", "end_effector")


def unit_vectors(robot, name, states, seed):
    rng = np.random.default_rng(seed)
    q, dq = robot.random_states(states, rng)
    qf, dqf, _ = quantize_states(q, dq)
    out = run_dataflow(fixed_constants(robot), qf, dqf)
    if name == "sincos":
        in_f, out_f = fields.SINCOS_IN, fields.POSE_IN
        items = [(i, {"q": int(out["q_clamped"][b, i]), "dq": int(out["dq_clamped"][b, i])})
                 for b in range(states) for i in range(robot.n)]
        exp = [(i, {"s": int(out["s"][b, i]), "c": int(out["c"][b, i]),
                    "dq": int(out["dq_clamped"][b, i])})
               for b in range(states) for i in range(robot.n)]
    else:
        in_f, out_f = fields.unit_fields(robot, name)
        items, exp = unit_items(out, name, in_f, out_f)
    return in_f, out_f, items, exp


def run_unit(name, sim, states=20, seed=7, robot_spec="panda"):
    robot = load_robot(robot_spec)
    in_f, out_f, items, exp = unit_vectors(robot, name, states, seed)
    (BUILD / "vectors").mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f"unit-{name}-", dir=BUILD / "vectors"))
    np.savez(work / "v.npz", in_fields=np.array(in_f), out_fields=np.array(out_f),
             links=np.array([k for k, _ in items]),
             ins=np.array([[d[f] for f in in_f] for _, d in items], dtype=np.int64),
             exp=np.array([[d[f] for f in out_f] for _, d in exp], dtype=np.int64))
    path = verilog(robot_spec, None, "units")
    tests, fails, _ = run_cocotb(sim, path, "units", "sim.tb_unit",
                                 {"CORKI_UNIT_VECTORS": str(work / "v.npz"), "CORKI_UNIT": name,
                                  "CORKI_SEED": str(seed)})
    return tests, fails
