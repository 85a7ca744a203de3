"""Python side of the chain testbench: model answers in, RTL answers out.

    res = run_chain(robot_spec, qf, dqf, sim="icarus", seed=1, tests="chain", **options)

Builds (cached) the Verilog of the dataflow pipeline for the robot and options, computes the
bit-accurate model's outputs for the states, runs sim/tb_dataflow.py under cocotb and returns
{"tests", "fails", "rtl": {p R dx dJdq h flags cycles tb_cycles}, "model": run_dataflow(...),
"timing": {latency, hw_cycles, ii} when the timing test ran}.
"""
from __future__ import annotations


import numpy as np

from golden.fixed.dataflow.top import fixed_constants, run_dataflow
from golden.robot import load_robot
from hw.build import verilog
from sim.runner import run_testbench

SAVED = ("p", "R", "dx", "dJdq", "h", "flags", "link_R", "link_p")


def run_chain(robot_spec, qf, dqf, sim="icarus", seed=1, tests="chain", ee_frame=None,
              stall_in=0.3, stall_out=0.3, robot=None, **options):
    robot = robot or load_robot(robot_spec, ee_frame)
    model = run_dataflow(fixed_constants(robot), qf, dqf)
    path = verilog(robot_spec, ee_frame, "dataflow", **options)
    vec = dict(n=robot.n, qf=np.asarray(qf, np.int64), dqf=np.asarray(dqf, np.int64),
               **{k: model[k] for k in SAVED})
    env = {"CORKI_SEED": str(seed), "CORKI_STALL_IN": str(stall_in),
           "CORKI_STALL_OUT": str(stall_out)}
    out = run_testbench(sim, path, "dataflow", "sim.tb_dataflow", vec, env, tests, "chain")
    out["model"] = model
    return out
