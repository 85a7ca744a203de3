"""Soak, watchdog and fault injection through the bus ports (sim/soak.py, sim/tb_soak.py on
Verilator): a short seeded soak with faults in `make test`, the 10,000-step one in the slow
set; the watchdog's reset value against the design's own measured worst-case step."""
import pytest

from golden.robot import load_robot
from hw.host.registers import WATCHDOG_MARGIN, WATCHDOG_RESET
from sim.runner import available_simulators

SEED = 1234
SIMS = available_simulators()
CONTROL_PERIOD_CYCLES = 100_000      # 1 kHz torque loop at the 100 MHz fabric clock


def _check(s, steps):
    print(s)
    assert s.get("fails") == 0, f"cocotb failures, see {s.get('results')}"
    assert s["steps"] >= steps
    for k in ("lost", "duplicated", "reordered", "mismatches", "counter_errors"):
        assert s[k] == 0, (k, s["errors"][:10])


@pytest.mark.skipif("verilator" not in SIMS, reason="Verilator not available")
def test_a_short_soak_with_faults_is_bit_exact_and_every_fault_is_seen_or_contained():
    """200 steps, seed 1234: random stalls, register writes, resets, and injected faults of
    every kind, in host-target and trajectory mode (segments ending or starting within a
    batch among them); 0 lost, duplicated, reordered, mismatched; counters consistent."""
    from sim.soak import run_soak, summary_line
    s = run_soak(200, SEED, "verilator", faults=True, progress=False)
    print(summary_line(s))
    _check(s, 200)
    assert sum(s["injected"].values()) > 0
    assert s["trajectory_steps"] > 0, "no step ran in trajectory mode"


@pytest.mark.slow
@pytest.mark.skipif("verilator" not in SIMS, reason="Verilator not available")
def test_the_10000_step_soak_with_faults():
    from sim.soak import run_soak, summary_line
    s = run_soak(10_000, 1, "verilator", faults=True, progress=False)
    print(summary_line(s))
    _check(s, 10_000)


def test_the_watchdog_reset_value_covers_the_full_step_with_its_margin():
    """WATCHDOG's reset value >= WATCHDOG_MARGIN x a full step (every group recomputed: the
    longest pattern) measured in amaranth.sim, and <= a tenth of a 1 kHz control period."""
    from sim.step import run_spaced, smooth_words
    robot = load_robot("panda")
    cycles, _ = run_spaced(robot, smooth_words(robot, 1))
    print(f"full step {cycles[0]} cycles, WATCHDOG reset {WATCHDOG_RESET}")
    assert WATCHDOG_RESET >= WATCHDOG_MARGIN * cycles[0]
    assert WATCHDOG_RESET <= CONTROL_PERIOD_CYCLES // 10


@pytest.mark.slow
def test_the_watchdog_reset_value_covers_every_gate_pattern_with_its_margin():
    from sim.step import cycles_by_update
    table = cycles_by_update(load_robot("panda"))
    print(table)
    assert WATCHDOG_RESET >= WATCHDOG_MARGIN * max(table.values())
