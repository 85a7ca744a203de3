"""Property tests (hypothesis; the failing example is printed and replayable with its seed):
the host's float -> fixed conversion rounds to nearest and saturates with a flag, and the
models keep their invariants on any state within the limits: M symmetric positive definite,
Lambda symmetric, the fixed model's torques within the effort limits after the clamp."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from golden.fixed.datapath.formats import ANGLE, JOINT_VEL, POS, TORQUE
from golden.robot import load_robot

FORMATS = [ANGLE, JOINT_VEL, POS, TORQUE]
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
