"""The whole accelerator driven only through its bus ports (Verilog top corki_axi, cocotbext-axi
masters with random pauses on every channel): configured over AXI4-Lite, state frames in and
result frames out over AXI4-Stream, every result frame bit-exact against the fixed model;
bad bus input answered right and counted (on Verilator where it is installed). >= 200 steps on
Verilator in `make test`; Icarus (about 4 s a step) runs 10 here and 200 in the slow set."""
import numpy as np
import pytest

from golden.numerics import make_targets
from golden.fixed.taskspace import control_step as ts
from golden.robot import load_robot
from golden.tsctc import terms
from sim.host import run_axi
from sim.runner import available_simulators
from sim.step import step_words

SEED = 6060
SIMS = available_simulators()
RUNS = ([pytest.param(("verilator", 200), id="verilator-200")] if "verilator" in SIMS else []) + (
    [pytest.param(("icarus", 10), id="icarus-10"),
     pytest.param(("icarus", 200), id="icarus-200", marks=pytest.mark.slow)]
    if "icarus" in SIMS else [])
# the bad-bus and driver tests on one simulator: Verilator's build is shared with the other
# corki_axi tests and runs a step in a fraction of a second (Icarus: ~4 s; Icarus meets the
# top in icarus-10)
FIRST_SIM = [s for s in ("verilator", "icarus") if s in SIMS][:1]


def random_floats(robot, count, seed, kp=300.0, kv=35.0, damping=0.02):
    rng = np.random.default_rng(seed)
    q, dq = robot.random_states(count, rng)
    t = terms(robot, q, dq)
    p_d, R_d, dx_d, ddx_d = make_targets(robot, t, rng)
    return dict(q=q, dq=dq, p_d=p_d, R_d=R_d, dx_d=dx_d, ddx_d=ddx_d, kp=kp, kv=kv,
                damping=damping)


def random_words(robot, count, seed):
    f = random_floats(robot, count, seed)
    return step_words(robot, f["q"], f["dq"], f["p_d"], f["R_d"], f["dx_d"], f["ddx_d"],
                      f["kp"], f["kv"], f["damping"])[0]


@pytest.mark.parametrize("run", RUNS)
def test_steps_through_the_bus_only_are_bit_exact(run):
    sim, count = run
    robot = load_robot("panda")
    words = random_words(robot, count, SEED)
    print(f"seed={SEED} sim={sim} steps={count}")
    res = run_axi("panda", words, sim=sim, seed=SEED, robot=robot, tests="steps")
    assert res["tests"] == 1 and res["fails"] == 0, f"cocotb failures, see {res['results']}"


@pytest.mark.parametrize("sim", FIRST_SIM)
def test_bad_bus_input_gets_the_right_response_a_count_and_the_next_access_right(sim):
    robot = load_robot("panda")
    words = random_words(robot, 2, SEED + 1)
    res = run_axi("panda", words, sim=sim, seed=SEED + 1, robot=robot, tests="bad_input")
    assert res["tests"] == 1 and res["fails"] == 0, f"cocotb failures, see {res['results']}"


@pytest.mark.parametrize("sim", FIRST_SIM)
def test_the_host_driver_runs_steps_on_the_simulation_backend_and_refuses_bad_input(sim):
    """hw.host.driver.Corki over sim.axi_backend.CocotbBackend: float gains and states in,
    torque words equal to the model's; NaN gains, damping 1.5, a negative threshold and an
    infinite q are refused before the bus sees them (STEPS unchanged)."""
    robot = load_robot("panda")
    floats = random_floats(robot, 3, SEED + 2)
    words = step_words(robot, floats["q"], floats["dq"], floats["p_d"], floats["R_d"],
                       floats["dx_d"], floats["ddx_d"], floats["kp"], floats["kv"],
                       floats["damping"])[0]
    res = run_axi("panda", words, sim=sim, seed=SEED + 2, robot=robot, tests="driver",
                  floats=floats)
    assert res["tests"] == 1 and res["fails"] == 0, f"cocotb failures, see {res['results']}"
