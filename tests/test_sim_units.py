"""cocotb, one testbench per unit (sin/cos, pose, velocity, acceleration, force, torque, end
effector) on the generated Verilog, Icarus and Verilator: outputs == fixed model under random
input gaps and output stalls, in order, none lost or duplicated, no item after the last
expected one; meta (link, mask, flags) == the model's (random mask and flags driven in)."""
import pytest

from sim.runner import available_simulators
from sim.units import UNIT_NAMES, run_unit

SEED = 4404


@pytest.mark.parametrize("sim", available_simulators())
@pytest.mark.parametrize("unit", UNIT_NAMES)
def test_unit_testbench_bit_exact(sim, unit):
    print(f"seed={SEED} sim={sim} unit={unit}")
    tests, fails = run_unit(unit, sim, states=12, seed=SEED)
    assert tests == 1 and fails == 0
