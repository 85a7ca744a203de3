"""Python side of the unit testbenches: model vectors for one unit, cocotb run, result.

    tests, fails = run_unit("pose", "icarus", states=20, seed=7)
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from golden.fixed.dataflow.top import fixed_constants, quantize_states, run_dataflow
from golden.fixed.datapath.formats import FLAG_OVERFLOW
from golden.fixed.datapath.program import execute
from golden.robot import load_robot
from hw.datapath import fields
from hw import registry
from hw.build import BUILD, verilog
from sim.runner import run_cocotb
from sim.vectors import unit_items

UNIT_NAMES = registry.names("datapath", "dataflow")


def item_saturation(spec, ins, batch):
    """(programs, batch) bool: whether program k saturates for state b in the model (as
    UnitSpec.run, but per program instead of or-ed over the unit)."""
    state, sat = {}, []
    for k, prog in enumerate(spec.programs):
        regs = dict(ins[k])
        if k > 0:
            regs.update(state)
        regs, s = execute(prog, regs, batch)
        sat.append(np.asarray(s, bool))
        state = {c: regs[src] for c, src in spec.carry.items() if src in regs}
    return np.array(sat).reshape(len(spec.programs), batch)


def unit_vectors(robot, name, states, seed):
    """(in fields, out fields, items, expected, meta): items / expected as from
    sim.vectors.unit_items; meta = (in_mask, in_flags, exp_flags) per item: seeded random mask
    and flags bits driven in, and the flags the unit must give out, the input's or-ed with
    FLAG_OVERFLOW where the model's program for that item saturates (the sin/cos unit passes
    meta through unchanged)."""
    rng = np.random.default_rng(seed)
    q, dq = robot.random_states(states, rng)
    qf, dqf, _ = quantize_states(q, dq)
    consts = fixed_constants(robot)
    out = run_dataflow(consts, qf, dqf)
    if registry.UNITS[name].model == "golden.fixed.datapath.sincos":    # either CORDIC
        in_f, out_f = fields.SINCOS_IN, fields.POSE_IN
        items = [(i, {"q": int(out["q_clamped"][b, i]), "dq": int(out["dq_clamped"][b, i])})
                 for b in range(states) for i in range(robot.n)]
        exp = [(i, {"s": int(out["s"][b, i]), "c": int(out["c"][b, i]),
                    "dq": int(out["dq_clamped"][b, i])})
               for b in range(states) for i in range(robot.n)]
        sat = np.zeros(len(items), bool)
    else:
        in_f, out_f = fields.unit_fields(robot, name)
        items, exp = unit_items(out, name, in_f, out_f)
        spec = consts.units[name]
        per = item_saturation(spec, out["units"][name][0], states)      # (programs, B)
        sat = per.T.reshape(-1)           # items are state-major, programs in link order
        assert [k for k, _ in items] == list(spec.link_order) * states
    mask = rng.integers(0, 1 << 5, len(items))
    flags = rng.integers(0, 1 << 4, len(items))
    exp_flags = flags | np.where(sat, FLAG_OVERFLOW, 0)
    return in_f, out_f, items, exp, (mask, flags, exp_flags)


def run_unit(name, sim, states=20, seed=7, robot_spec="panda"):
    robot = load_robot(robot_spec)
    in_f, out_f, items, exp, (mask, flags, exp_flags) = unit_vectors(robot, name, states, seed)
    (BUILD / "vectors").mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f"unit-{name}-", dir=BUILD / "vectors"))
    np.savez(work / "v.npz", in_fields=np.array(in_f), out_fields=np.array(out_f),
             links=np.array([k for k, _ in items]),
             exp_links=np.array([k for k, _ in exp]),
             mask=mask, flags=flags, exp_flags=exp_flags,
             ins=np.array([[d[f] for f in in_f] for _, d in items], dtype=np.int64),
             exp=np.array([[d[f] for f in out_f] for _, d in exp], dtype=np.int64))
    path = verilog(robot_spec, None, "units")
    tests, fails, _ = run_cocotb(sim, path, "units", "sim.tb_unit",
                                 {"CORKI_UNIT_VECTORS": str(work / "v.npz"), "CORKI_UNIT": name,
                                  "CORKI_SEED": str(seed)})
    return tests, fails
