"""cocotb, whole dataflow chain on the generated Verilog, Icarus and Verilator.

Seeded random Panda states within limits (1,000 on Verilator and 100 on Icarus in `make
test`; 1,000 on Icarus in the slow set: Icarus takes ~0.3 s a state) + edge
cases (joint limits, zero / maximum velocity) + states beyond the limits: every output bit-exact against the fixed model (checked
in the testbench and again here), SI outputs against Pinocchio within SI_TOLERANCE, the II of
a burst equal to the pacer's cycles per step (sim.timeline.pacer_ii), random gaps
and back-pressure (nothing lost, duplicated, reordered), reset mid-step then a clean restart,
per-link poses in the scratchpad. Each design is built once per session (hw/build.py cache).
"""
import numpy as np
import pytest

from golden.fixed.dataflow.top import (SI_TOLERANCE, fixed_constants, input_stage, quantize_states,
                                   to_si)
from golden.fixed.datapath.formats import ANGLE, FLAG_DQ_CLAMPED, FLAG_Q_CLAMPED, JOINT_VEL
from golden.robot import load_robot
from sim.chain import run_chain
from sim.runner import available_simulators
from sim.timeline import pacer_ii
from sim.vectors import edge_states, pinocchio_outputs

SEED = 4403
SIMS = available_simulators()
STATES = {"verilator": 1000, "icarus": 100, "icarus-1000": 1000}     # random states per run
RUNS = ([pytest.param("verilator", id="verilator")] if "verilator" in SIMS else []) + (
    [pytest.param("icarus", id="icarus"),
     pytest.param("icarus-1000", id="icarus-1000", marks=pytest.mark.slow)]
    if "icarus" in SIMS else [])


def panda_states(count):
    robot = load_robot("panda")
    rng = np.random.default_rng(SEED)
    q, dq = robot.random_states(count, rng)
    (eq, edq), (bq, bdq) = edge_states(robot)
    return robot, np.concatenate([q, eq, bq]), np.concatenate([dq, edq, bdq]), len(bq)


@pytest.mark.parametrize("run", RUNS)
def test_chain_bit_exact_and_within_tolerance_under_backpressure(run):
    """One simulator run, every check (a run is costly: one test, so pytest-xdist workers never
    repeat it): cocotb tests pass; RTL == model word for word; SI vs Pinocchio; flags; cycles."""
    sim = run.split("-")[0]
    robot, q, dq, n_beyond = panda_states(STATES[run])
    qf, dqf, _ = quantize_states(q, dq)
    print(f"sim={sim} seed={SEED} states={len(q)} (random {STATES[run]}, "
          f"beyond limits {n_beyond})")
    res = run_chain("panda", qf, dqf, sim=sim, seed=SEED, robot=robot,
                    tests="timing,chain,reset_mid_step")
    assert res["tests"] == 3 and res["fails"] == 0, f"cocotb failures, see {res['results']}"
    rtl, model = res["rtl"], res["model"]
    for name in ("p", "R", "dx", "dJdq", "h", "flags"):
        got = rtl[name].reshape(model[name].shape)
        assert np.array_equal(got, model[name]), f"{name}: {np.sum(got != model[name])} differ"
    # SI against Pinocchio; beyond-limit states are refereed at their clamped values.
    qc, dqc, _ = input_stage(fixed_constants(robot), qf, dqf)
    ref = pinocchio_outputs(robot, ANGLE.to_float(qc), JOINT_VEL.to_float(dqc))
    si = to_si({k: rtl[k].reshape(model[k].shape) for k in ("p", "R", "dx", "dJdq", "h")})
    for name in ("p", "R", "dx", "dJdq", "h"):
        err = np.abs(si[name] - ref[name]).max()
        print(f"{name}: max abs err vs Pinocchio {err:.3g}")
        assert err <= SI_TOLERANCE[name], f"{name}: {err:.3g} > {SI_TOLERANCE[name]:g}"
    flags = rtl["flags"]
    assert not flags[:-n_beyond].any(), "a state within limits was flagged"
    assert ((flags[-n_beyond:] & (FLAG_Q_CLAMPED | FLAG_DQ_CLAMPED)) != 0).all()
    t = res["timing"]
    pacer, pacer_cycles = pacer_ii(robot)
    print(f"latency {t['latency']:.0f} cycles, II {t['ii']:.1f} cycles (pacer {pacer}: "
          f"{pacer_cycles} cycles per step)")
    assert t["latency"] == t["hw_cycles"] > 0
    # II bound from the schedules: no unit is idle waiting for another in a burst, so steps
    # follow each other as fast as the slowest unit takes a step's links (and no faster).
    assert t["ii"] <= pacer_cycles, f"II {t['ii']} > {pacer_cycles}: a unit waits in the burst"
    assert t["ii"] >= pacer_cycles, f"II {t['ii']} < {pacer_cycles}: the II measurement is wrong"
    assert (rtl["cycles"] >= t["latency"]).all()


@pytest.mark.parametrize("sim", [pytest.param(s, marks=pytest.mark.slow) if s == "verilator"
                                 else s for s in SIMS])
def test_second_arm_ur5_chain_bit_exact(sim):
    robot = load_robot("ur5")
    rng = np.random.default_rng(SEED + 1)
    print(f"sim={sim} seed={SEED + 1}")
    q, dq = robot.random_states(40, rng)
    qf, dqf, _ = quantize_states(q, dq)
    res = run_chain("ur5", qf, dqf, sim=sim, seed=SEED + 1, robot=robot, tests="chain")
    assert res["tests"] == 1 and res["fails"] == 0, f"see {res['results']}"
    assert np.array_equal(res["rtl"]["h"], res["model"]["h"])


def test_both_simulators_are_available():
    assert SIMS == ["icarus", "verilator"], f"found only {SIMS}"
