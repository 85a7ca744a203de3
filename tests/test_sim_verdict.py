"""make sim's verdict (sim/run.py): PASS only when cocotb passes, nothing mismatches and every
printed bound holds; on synthetic numbers, no simulation."""
import numpy as np
import pytest

from sim import run
from sim.run import bound_checks, check_cell, verdict

BOUNDS = {"p": 1e-7, "h": 2e-4}


def test_every_bound_within_passes_and_a_value_at_its_bound_holds():
    checks = bound_checks({"p": 3e-8, "h": 2e-4}, BOUNDS)
    assert [ok for *_, ok in checks] == [True, True]
    assert verdict(3, 0, 0, checks)
    assert check_cell(checks[0]) == "3e-08 <= 1e-07"


@pytest.mark.parametrize("name", list(BOUNDS))
def test_one_exceeded_bound_fails_the_row(name):
    values = {"p": 3e-8, "h": 1e-5}
    values[name] = BOUNDS[name] * 1.01
    checks = bound_checks(values, BOUNDS)
    assert [c[0] for c in checks if not c[3]] == [name]
    assert not verdict(3, 0, 0, checks)
    bad = next(c for c in checks if not c[3])
    assert ">" in check_cell(bad) and "FAIL" in check_cell(bad)


@pytest.mark.parametrize("values", [{"p": 3e-8}, {"p": 3e-8, "h": float("nan")}])
def test_a_missing_or_nan_value_fails_its_check(values):
    checks = bound_checks(values, BOUNDS)
    assert not checks[1][3] and not verdict(3, 0, 0, checks)


def test_cocotb_failures_mismatches_or_no_tests_fail_even_within_bounds():
    checks = bound_checks({"p": 0.0, "h": 0.0}, BOUNDS)
    assert not verdict(3, 1, 0, checks)
    assert not verdict(3, 0, 2, checks)
    assert not verdict(0, 0, 0, checks)


def test_a_further_table_adds_its_own_rows_and_bounds_through_the_same_function():
    """E.g. a whole-step table: task-space torque errors with their own bound."""
    checks = bound_checks({"p": 1e-8}, {"p": 1e-7}) + bound_checks({"tau": 2e-2}, {"tau": 1e-2})
    assert not verdict(1, 0, 0, checks)
    assert verdict(1, 0, 0, checks[:1])


@pytest.mark.parametrize("offset,exit_code", [(0, 0), (1 << 16, 1)])
def test_summary_exit_code_follows_the_si_bounds(monkeypatch, capsys, offset, exit_code):
    """cmd_summary with the simulation replaced by the fixed model (bit-exact by construction):
    the model's own h shifted by `offset` lsb keeps it bit-exact with cocotb passing, so only
    the bound on h vs Pinocchio can make the summary FAIL."""
    import sim.chain
    import sim.runner
    from golden.fixed.dataflow.top import fixed_constants, run_dataflow

    def fake_run_chain(spec, qf, dqf, robot=None, **_):
        model = dict(run_dataflow(fixed_constants(robot), qf, dqf))
        model["h"] = model["h"] + offset
        rtl = {k: model[k] for k in run.OUTPUTS + ("flags",)}
        return {"tests": 3, "fails": 0, "model": model, "rtl": rtl,
                "timing": {"latency": 197.0, "ii": 84.0}}

    def fake_run_step(spec, words, robot=None, **_):
        """The whole-step table's run, with the fixed model as the RTL (bit-exact)."""
        import sim.step as st
        _, out = st.model_step(robot, words)
        _, tsu = st.payload_maps(robot)
        rtl = {k[4:]: v for k, v in st.expected_fields(tsu, out).items()}
        rtl["cycles"] = np.full((len(words["q"]), 1), 553)
        return {"tests": 3, "fails": 0, "model": out, "rtl": rtl, "tsu": tsu,
                "timing": {"latency": 553.0, "ii": 553.0}}

    import sim.step
    monkeypatch.setattr(sim.step, "run_step", fake_run_step)
    # the ablation's nine amaranth.sim runs decide no exit code (make sim measures them)
    monkeypatch.setattr(sim.step, "whole_step_ablation", lambda robot: [("the design", 553)])
    # nor does the gate's skip count (an amaranth.sim run, ~20 s; tests/test_gate.py checks it)
    from golden.fixed.taskspace.gate import GROUP_NAMES
    monkeypatch.setattr(sim.step, "gate_skips", lambda robot: dict.fromkeys(GROUP_NAMES, 0.5))
    monkeypatch.setattr(sim.chain, "run_chain", fake_run_chain)
    monkeypatch.setattr(sim.runner, "available_simulators", lambda: ["icarus"])
    monkeypatch.setattr(sim.runner, "simulator_version", lambda s: "fake")
    assert run.main(["summary", "--states", "3", "--seed", "1"]) == exit_code
    out = capsys.readouterr().out
    print(out)
    assert ("> 0.0002 FAIL" in out) == bool(offset)
    dataflow, step = out.split("Whole control step")
    assert ("PASS (3/3" in dataflow) == (not offset)
    assert "(target 400: MISSED)" in step and "PASS (3/3" in step   # model == RTL: passes
