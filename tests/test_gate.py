"""The approximation gate: its rule (golden/fixed/taskspace/gate.py), the gated task-space model against
the ungated one, and the RTL (hw/taskspace/gate.py inside hw.taskspace.control_step.ControlStep)
bit-exact against the model on a smooth sequence, counters included."""
import dataclasses

import numpy as np
import pytest

from golden.fixed.taskspace import gate
from golden.fixed.datapath.formats import ANGLE
from golden.robot import load_robot
from sim.step import model_step, smooth_words
from tests.test_hw_taskspace import run_control_step

SEED = 4343


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def test_factor_words_fit_their_bits_and_come_from_the_robot(panda):
    words, fracs = gate.factor_words(panda)
    from golden.sensitivity import impact_factors
    raw = impact_factors(panda)
    for g, name in enumerate(gate.GROUP_NAMES):
        assert max(words[g]) < 1 << gate.FACTOR_BITS
        assert max(words[g]) >= 1 << (gate.FACTOR_BITS - 1)       # scaled to use the bits
        got = np.asarray(words[g]) * 2.0 ** -fracs[g]
        assert np.allclose(got, raw[name], atol=2.0 ** -fracs[g])


def test_rule_updates_first_then_skips_small_moves_and_counts(panda):
    st = gate.GateState(panda.n)
    q = [int(x) for x in np.zeros(panda.n)]
    thr = gate.threshold_word(0.01)
    assert gate.decide(panda, st, q, 5, thr, True) == gate.ALL_UPDATED   # after reset
    assert gate.decide(panda, st, q, 5, thr, True) == 0                  # nothing moved
    assert gate.decide(panda, st, q, 6, thr, True) == 1 << gate.LAMBDA   # damping changed
    big = list(q)
    big[1] += 1 << 28                                                   # joint 2 by 1 rad
    assert gate.decide(panda, st, big, 6, thr, True) == gate.ALL_UPDATED
    assert gate.decide(panda, st, big, 6, thr, False) == gate.ALL_UPDATED    # gate off
    assert st.updates == [3, 3, 4] and st.skips == [2, 2, 1]


def test_threshold_is_compared_exactly_at_the_boundary(panda):
    """A move whose score equals the threshold is reused; one LSB of score more is not."""
    words, fracs = gate.factor_words(panda)
    g = gate.GROUP_NAMES.index("J")
    i = int(np.argmax(words[g]))
    scale = fracs[g] + ANGLE.frac - gate.DIFF_SHIFT - gate.THRESHOLD.frac
    assert scale >= 0
    d = 1 << scale                                # |dq_i| >> DIFF_SHIFT
    thr = words[g][i]                             # = score exactly, in THRESHOLD units
    st = gate.GateState(panda.n)
    q0 = [0] * panda.n
    gate.decide(panda, st, q0, 0, thr, True)
    q1 = list(q0)
    q1[i] = d << gate.DIFF_SHIFT
    assert not gate.decide(panda, st, q1, 0, thr, True) >> g & 1      # equal: reused
    q1[i] += 1 << gate.DIFF_SHIFT                                      # one more LSB
    assert gate.decide(panda, st, q1, 0, thr, True) >> g & 1


def test_bad_thresholds_are_refused():
    for bad in (-0.1, float("nan"), float("inf"), 1e6):
        with pytest.raises(ValueError):
            gate.threshold_word(bad)


def test_gate_with_threshold_zero_equals_the_gate_off(panda):
    words_off = smooth_words(panda, 6)
    words_on = smooth_words(panda, 6, gate_on=True, threshold=0.0)
    _, off = model_step(panda, words_off)
    _, on = model_step(panda, words_on)
    assert np.array_equal(off.tau, on.tau) and np.array_equal(off.flags, on.flags)
    assert list(on.updated) == [gate.ALL_UPDATED] * 6


def test_gated_steps_reuse_the_last_update_of_each_group(panda):
    """A skipped group's outputs (J rows 0-2, M, Lambda) are bit for bit those of its last
    update; the ungated model with that step's state differs (the reuse is real)."""
    words = smooth_words(panda, 12, gate_on=True, threshold=0.004)
    _, on = model_step(panda, words)
    assert len(set(on.updated.tolist())) > 1, on.updated
    last = {}
    for b, bits in enumerate(on.updated):
        for g, name in enumerate(gate.GROUP_NAMES):
            mat = {"J": on.J[b, :3], "M": on.M[b], "Lambda": on.Lambda[b]}[name]
            if bits >> g & 1:
                last[name] = mat.copy()
            else:
                assert np.array_equal(mat, last[name]), (b, name)


def test_gated_steps_are_bit_exact_in_rtl_with_counters(panda):
    words = smooth_words(panda, 8, gate_on=True, threshold=0.004)
    _, out = model_step(panda, words)
    print(f"updated bits per step: {out.updated.tolist()}")
    assert len(set(out.updated.tolist())) > 1
    got, dut = run_control_step(panda, words, options=words["opts"], counters=True)
    assert [r["tau"] for r in got] == [[int(x) for x in row] for row in out.tau]
    assert [r["flags"] for r in got] == [int(f) for f in out.flags]
    assert [r["updated"] for r in got] == [int(u) for u in out.updated]
    for f in dut.tsu.out_fields:
        assert [r[f] for r in got] == [int(v) for v in out.regs[f]], f
    st = gate.GateState(panda.n)
    for q in [np.asarray(x) for x in out_q(panda, words)]:
        gate.decide(panda, st, q, int(words["damping"]), words["opts"].threshold, True)
    assert got[-1]["updates"] == st.updates and got[-1]["skips"] == st.skips


def out_q(robot, words):
    """The clamped q the gate sees (golden.fixed.dataflow.top's input stage)."""
    from golden.fixed.dataflow.top import fixed_constants, input_stage
    return input_stage(fixed_constants(robot), words["q"], words["dq"])[0]


def test_factor_registers_other_than_the_urdfs_change_the_decisions_bit_exactly(panda):
    """The impact factors are registers: halving J's and zeroing M's factors changes which
    groups the gate skips, in the model and in the RTL alike (amaranth.sim)."""
    words = smooth_words(panda, 8, gate_on=True, threshold=0.004)
    base = gate.factor_words(panda)[0]
    mine = (tuple(w // 2 for w in base[0]), tuple(0 for _ in base[1]), tuple(base[2]))
    words_mine = {**words, "opts": dataclasses.replace(words["opts"], factors=mine)}
    _, ref = model_step(panda, words)
    _, out = model_step(panda, words_mine)
    assert list(out.updated) != list(ref.updated)
    assert all(u & 2 == 0 for u in list(out.updated)[1:])      # M's score is 0: never updated
    got, _ = run_control_step(panda, words_mine, options=words_mine["opts"], counters=True)
    assert [r["updated"] for r in got] == [int(u) for u in out.updated]
    assert [r["tau"] for r in got] == [[int(x) for x in row] for row in out.tau]


def test_m_and_lambda_due_together_take_j_with_them_in_model_and_rtl(panda):
    """J's factors 0, M's and Lambda's the largest word, threshold 0: the second step has M
    and Lambda due and J not, and the gate decides every group (TOGETHER: that step runs the
    whole program, which is faster than M's and Lambda's segments in sequence)."""
    words = smooth_words(panda, 2, gate_on=True, threshold=0.0)
    top = (1 << gate.FACTOR_BITS) - 1
    factors = ((0,) * panda.n, (top,) * panda.n, (top,) * panda.n)
    words = {**words, "opts": dataclasses.replace(words["opts"], factors=factors)}
    _, out = model_step(panda, words)
    wanted = (1 << gate.GROUP_NAMES.index("M")) | (1 << gate.LAMBDA)
    assert gate.decided(wanted) == gate.ALL_UPDATED
    assert list(out.updated) == [gate.ALL_UPDATED, gate.ALL_UPDATED]
    got, _ = run_control_step(panda, words, options=words["opts"], counters=True)
    assert [r["updated"] for r in got] == [gate.ALL_UPDATED] * 2
    assert got[-1]["updates"] == [2, 2, 2] and got[-1]["skips"] == [0, 0, 0]
