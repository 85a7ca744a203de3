"""Property tests (hypothesis; the failing example is printed and replayable with its seed):
the host's float -> fixed conversion rounds to nearest and saturates with a flag (every format
the host converts to), a program statement rounds half up once and saturates with a flag, the
host's validators accept exactly their words' range, and the models keep their invariants on
any state within the limits: M symmetric positive definite, Lambda symmetric, the fixed
model's torques within the effort limits after the clamp; on any state the words can carry
(beyond the limits too): clamped and flagged, M and Lambda exactly symmetric and positive
definite, |tau| within the limits. docs/RELIABILITY.md lists them."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from golden.fixed.datapath.formats import (ANG_ACC, ANG_VEL, ANGLE, JOINT_VEL, LIN_ACC,
                                           LIN_VEL, POS, ROT, TORQUE)
from golden.fixed.taskspace import control_step as ts
from golden.fixed.taskspace.gate import THRESHOLD
from golden.robot import load_robot

# every format a float becomes on the host side: states, targets, torques, the registers
FORMATS = [ANGLE, JOINT_VEL, POS, ROT, LIN_VEL, ANG_VEL, LIN_ACC, ANG_ACC, TORQUE, ts.GAIN,
           ts.DAMPING, THRESHOLD]
PANDA = load_robot("panda")
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@pytest.mark.parametrize("fmt", FORMATS, ids=lambda f: f.name)
@given(x=finite)
@settings(max_examples=300, deadline=None)
def test_conversion_rounds_to_nearest_or_saturates_with_a_flag(fmt, x):
    word, sat = fmt.to_fixed(x)
    word, sat = int(word), bool(sat)
    assert fmt.min_int <= word <= fmt.max_int
    if fmt.min_value <= x <= fmt.max_value:
        assert not sat and abs(fmt.to_float(word) - x) <= fmt.lsb / 2
    elif x > fmt.max_value + fmt.lsb / 2:
        assert sat and word == fmt.max_int
    elif x < fmt.min_value - fmt.lsb / 2:
        assert sat and word == fmt.min_int


@pytest.mark.parametrize("fmt", FORMATS, ids=lambda f: f.name)
@given(data=st.data())
@settings(max_examples=200, deadline=None)
def test_every_word_converts_back_exactly(fmt, data):
    word = data.draw(st.integers(fmt.min_int, fmt.max_int))
    back, sat = fmt.to_fixed(fmt.to_float(word))
    assert int(back) == word and not bool(sat)


@pytest.mark.parametrize("fmt", FORMATS, ids=lambda f: f.name)
def test_non_finite_values_saturate_with_a_flag(fmt):
    words, sat = fmt.to_fixed(np.array([np.nan, np.inf, -np.inf]))
    assert sat.all() and words[1] == fmt.max_int and words[2] == fmt.min_int


def _state(data, robot):
    unit = st.floats(0.0, 1.0)
    q = np.array([data.draw(unit) for _ in range(robot.n)])
    dq = np.array([data.draw(unit) for _ in range(robot.n)])
    return (robot.q_min + q * (robot.q_max - robot.q_min),
            (2 * dq - 1) * robot.dq_max)


@given(data=st.data())
@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_mass_matrix_is_symmetric_positive_definite_and_lambda_symmetric(data):
    from golden.tsctc import terms
    q, dq = _state(data, PANDA)
    t = terms(PANDA, q, dq, damping=0.01)
    assert np.allclose(t.M, t.M.T, atol=1e-12)
    assert np.linalg.eigvalsh(t.M).min() > 0
    assert np.allclose(t.Lambda, t.Lambda.T, rtol=1e-9, atol=1e-9 * np.abs(t.Lambda).max())


@given(data=st.data())
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_fixed_model_torques_stay_within_the_effort_limits(data):
    """Any state within the limits, targets up to 0.5 m off: the clamped torque words never
    exceed the URDF limits, and a clamp is always flagged."""
    from golden.fixed.datapath.formats import FLAG_TAU_CLAMPED
    from golden.tsctc import pose
    from sim.step import model_step, step_words
    q, dq = _state(data, PANDA)
    p, R = pose(PANDA, q)
    off = np.array([data.draw(st.floats(-0.5, 0.5)) for _ in range(3)])
    words, _ = step_words(PANDA, q[None], dq[None], (p + off)[None], R[None],
                          np.zeros((1, 6)), np.zeros((1, 6)), 400.0, 40.0, 0.01)
    _, out = model_step(PANDA, words)
    assert np.all(np.abs(TORQUE.to_float(out.tau[0])) <= PANDA.tau_max + TORQUE.lsb)
    if np.any(out.tau[0] != out.tau_raw[0]):
        assert out.flags[0] & FLAG_TAU_CLAMPED


@given(x=st.integers(-(1 << 31), (1 << 31) - 1), y=st.integers(-(1 << 31), (1 << 31) - 1))
@settings(max_examples=300, deadline=None)
def test_a_statement_rounds_its_exact_sum_half_up_once_and_saturates_with_a_flag(x, y):
    """z = x y + x / 2 (ROT words, 30 fraction bits): the exact sum, rounded half up once to
    ROT, saturated to its word with the flag set exactly when it had to."""
    from golden.fixed.datapath.program import UnitBuilder, execute
    b = UnitBuilder({"x": ROT, "y": ROT})
    b.stmt("z", ROT, [("x", "y"), ("x", 0.5)])
    regs, sat = execute(b.program(["z"]), {"x": np.array([x]), "y": np.array([y])}, 1)
    exact2 = x * y + x * (1 << 29)                    # the sum in units of 2^-60
    rounded = (exact2 + (1 << 29)) >> 30              # half up, Python's floor shift
    want = min(max(rounded, ROT.min_int), ROT.max_int)
    assert int(regs["z"][0]) == want
    assert bool(sat[0]) == (want != rounded)


@given(x=st.floats(allow_nan=True, allow_infinity=True, width=64))
@settings(max_examples=300, deadline=None)
def test_host_validators_accept_exactly_their_words_range_and_round_to_nearest(x):
    """gains_fixed, damping_fixed, threshold_word: a value is refused (ValueError) or becomes
    the nearest word of its format, never a saturated or out-of-range one."""
    from golden.fixed.taskspace.gate import threshold_word
    checks = [(lambda v: ts.gains_fixed(v, v, 1)[0][0, 0], ts.GAIN, x <= ts.GAIN.max_value),
              (lambda v: ts.damping_fixed(v, 1)[0], ts.DAMPING,
               x < 1.0 and (x == 0 or x >= ts.DAMPING.lsb / 2)),
              (threshold_word, THRESHOLD, x <= THRESHOLD.max_value)]
    for convert, fmt, fits in checks:
        ok = bool(np.isfinite(x) and x >= 0 and fits)
        try:
            word = int(convert(x))
        except ValueError:
            assert not ok, (fmt.name, x)
            continue
        assert ok or x <= fmt.max_value + fmt.lsb / 2, (fmt.name, x)
        assert 0 <= word <= fmt.max_int and abs(word * fmt.lsb - x) <= fmt.lsb / 2


@given(data=st.data())
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_any_state_the_words_carry_is_clamped_and_flagged_with_m_and_lambda_symmetric_and_tau_bounded(
        data):
    """q and dq anywhere in their words (ANGLE +-8 rad, JOINT_VEL +-16 rad/s: far beyond the
    limits too), targets 0.2 m off: the fixed model clamps q and dq to the limits and flags
    exactly the steps that needed it, its M and Lambda are exactly symmetric and positive
    definite, and |tau| stays within the effort limits."""
    from golden.fixed.datapath.formats import FLAG_DQ_CLAMPED, FLAG_Q_CLAMPED
    from golden.tsctc import pose
    from sim.step import model_step, step_words
    n = PANDA.n
    qw = np.array([data.draw(st.integers(ANGLE.min_int, ANGLE.max_int)) for _ in range(n)])
    dqw = np.array([data.draw(st.integers(JOINT_VEL.min_int, JOINT_VEL.max_int))
                    for _ in range(n)])
    q, dq = ANGLE.to_float(qw), JOINT_VEL.to_float(dqw)
    qc = np.clip(q, PANDA.q_min, PANDA.q_max)
    p, R = pose(PANDA, qc)
    words, _ = step_words(PANDA, q[None], dq[None], (p + 0.2)[None], R[None], np.zeros((1, 6)),
                          np.zeros((1, 6)), 400.0, 40.0, 0.01)
    words["q"][0], words["dq"][0] = qw, dqw          # exactly the drawn words
    df, out = model_step(PANDA, words)
    got_q = ANGLE.to_float(df["q_clamped"][0])
    assert np.all(got_q >= PANDA.q_min - ANGLE.lsb) and np.all(got_q <= PANDA.q_max + ANGLE.lsb)
    assert np.all(np.abs(JOINT_VEL.to_float(df["dq_clamped"][0])) <= PANDA.dq_max
                  + JOINT_VEL.lsb)
    beyond_q = np.any((q < PANDA.q_min) | (q > PANDA.q_max))
    beyond_dq = np.any(np.abs(dq) > PANDA.dq_max)
    assert bool(out.flags[0] & FLAG_Q_CLAMPED) == beyond_q
    assert bool(out.flags[0] & FLAG_DQ_CLAMPED) == beyond_dq
    for name, fmt in (("M", ts.MASS_TS), ("Lambda", ts.LAMBDA)):
        A = getattr(out, name)[0]
        assert np.array_equal(A, A.T), name
        assert np.linalg.eigvalsh(fmt.to_float(A)).min() > 0, name
    assert np.all(np.abs(out.tau[0]) <= ts.tau_limit(PANDA))
