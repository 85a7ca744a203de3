"""The float golden TS-CTC model against Pinocchio, finite differences and its own batching."""
import numpy as np
import pytest

from golden.referee import PinocchioReferee
from golden.robot import load_robot
from golden.tsctc import axis_rotation, clamp_torque, control, orientation_error, terms

SEED = 20261213
STATES = 1000
ROBOTS = ["panda", "ur5"]          # the 7-DoF target and one 6-DoF arm from example-robot-data
TOL = 1e-9                         # SPEC §4: relative, on every term
DIRECT_TERMS = ["p", "R", "J", "dx", "dJdq", "M", "h"]


@pytest.fixture(scope="module", params=ROBOTS)
def robot_batch(request):
    robot = load_robot(request.param)
    rng = np.random.default_rng(SEED)
    print(f"seed={SEED} robot={robot.name} states={STATES}")
    q, dq = robot.random_states(STATES, rng)
    return robot, q, dq, terms(robot, q, dq), PinocchioReferee(robot).terms(q, dq)


def rel_err(a, b):
    """Per-state normwise relative error max|a - b| / max|b|."""
    axes = tuple(range(1, a.ndim))
    return np.max(np.abs(a - b), axis=axes) / np.max(np.abs(b), axis=axes)


@pytest.mark.parametrize("name", DIRECT_TERMS)
def test_term_matches_pinocchio(robot_batch, name):
    robot, q, dq, golden, ref = robot_batch
    err = rel_err(getattr(golden, name), ref[name])
    assert err.max() <= TOL, f"{robot.name} {name}: worst state {err.argmax()} rel err {err.max():.2e}"


def test_lambda_inverse_matches_pinocchio(robot_batch):
    robot, q, dq, golden, ref = robot_batch
    mine = golden.J @ golden.Minv @ golden.J.transpose(0, 2, 1)
    assert rel_err(mine, ref["Lambda_inv"]).max() <= TOL


@pytest.mark.parametrize("name", ["Lambda", "hx"])
def test_lambda_and_hx_match_pinocchio(robot_batch, name):
    """1e-9 wherever inverting J M^-1 J^T is well posed (cond <= 1e6); beyond that the bound
    grows with the condition number, as any inversion's forward error does (cond * 1e-15)."""
    robot, q, dq, golden, ref = robot_batch
    cond = np.linalg.cond(ref["Lambda_inv"])
    tol = np.maximum(TOL, cond * 1e-15)
    err = rel_err(getattr(golden, name), ref[name])
    assert np.all(err <= tol), f"{name}: worst {err.max():.2e} at cond {cond[err.argmax()]:.1e}"
    assert np.mean(cond <= 1e6) > 0.9       # the bound is 1e-9 for the bulk of the states


def test_batch_and_single_state_calls_agree(robot_batch):
    robot, q, dq, golden, _ = robot_batch
    for b in range(0, STATES, 97):
        single = terms(robot, q[b], dq[b])
        for name in DIRECT_TERMS + ["Lambda", "hx"]:
            np.testing.assert_allclose(getattr(single, name), getattr(golden, name)[b],
                                       rtol=1e-12, atol=1e-12 * np.abs(getattr(golden, name)[b]).max())


def test_dx_is_the_time_derivative_of_the_pose(robot_batch):
    robot, q, dq, golden, _ = robot_batch
    step = 1e-6
    q0, dq0 = q[:50], dq[:50]
    ahead, back = terms(robot, q0 + step * dq0, dq0), terms(robot, q0 - step * dq0, dq0)
    v_fd = (ahead.p - back.p) / (2 * step)
    dR = (ahead.R - back.R) / (2 * step)
    w_fd = (dR @ golden.R[:50].transpose(0, 2, 1))[:, [2, 0, 1], [1, 2, 0]]   # vee of [w]x
    np.testing.assert_allclose(v_fd, golden.dx[:50, :3], atol=1e-6)
    np.testing.assert_allclose(w_fd, golden.dx[:50, 3:], atol=1e-6)


def test_dJdq_is_the_time_derivative_of_dx_at_zero_ddq(robot_batch):
    robot, q, dq, golden, _ = robot_batch
    step = 1e-6
    q0, dq0 = q[:50], dq[:50]
    ahead, back = terms(robot, q0 + step * dq0, dq0), terms(robot, q0 - step * dq0, dq0)
    np.testing.assert_allclose((ahead.dx - back.dx) / (2 * step), golden.dJdq[:50],
                               atol=1e-5 * np.abs(golden.dJdq[:50]).max())


def test_control_matches_the_formula_on_pinocchio_terms(robot_batch):
    robot, q, dq, _, _ = robot_batch
    rng = np.random.default_rng(SEED + 1)
    B = 200
    q, dq = q[:B], dq[:B]
    damping = 0.01
    ref = PinocchioReferee(robot).terms(q, dq, damping=damping)
    p_d = ref["p"] + rng.normal(scale=0.03, size=(B, 3))
    R_d = np.stack([axis_rotation(a / np.linalg.norm(a), np.array([0.05]))[0] @ R
                    for a, R in zip(rng.normal(size=(B, 3)), ref["R"])])
    dx_d, ddx_d = rng.normal(size=(B, 6)) * 0.2, rng.normal(size=(B, 6))
    kp, kv = 400.0, 40.0
    e = np.concatenate([p_d - ref["p"], orientation_error(ref["R"], R_d)], axis=1)
    F = np.einsum("bij,bj->bi", ref["Lambda"], ddx_d + kp * e + kv * (dx_d - ref["dx"])) + ref["hx"]
    expect = np.einsum("bji,bj->bi", ref["J"], F)
    got = control(robot, q, dq, p_d, R_d, dx_d, ddx_d, kp, kv, damping=damping)
    assert rel_err(got, expect).max() <= 1e-9


def test_orientation_error_is_the_small_rotation_vector():
    rng = np.random.default_rng(SEED + 2)
    axis = rng.normal(size=3); axis /= np.linalg.norm(axis)
    u = rng.normal(size=3)
    R = axis_rotation(u / np.linalg.norm(u), np.array([0.7]))[0]
    R_d = axis_rotation(axis, np.array([1e-4]))[0] @ R
    np.testing.assert_allclose(orientation_error(R, R_d), 1e-4 * axis, atol=1e-11)


def test_null_space_damping_does_not_disturb_the_task_acceleration():
    robot = load_robot("panda")
    rng = np.random.default_rng(SEED + 3)
    q, dq = robot.random_states(20, rng)
    t = terms(robot, q, dq)
    args = (t.p, t.R, np.zeros((20, 6)), np.zeros((20, 6)), 100.0, 20.0)
    diff = control(robot, q, dq, *args, kn=5.0) - control(robot, q, dq, *args)
    assert np.abs(diff).max() > 1e-3                        # the term does something ...
    task_acc = np.einsum("bij,bj->bi", t.J @ t.Minv, diff)  # ... that J M^-1 cannot see
    assert np.abs(task_acc).max() <= 1e-9 * np.abs(diff).max() * np.abs(t.J @ t.Minv).max()


def test_clamp_flags_torques_beyond_effort_limits():
    robot = load_robot("panda")
    tau = np.stack([0.5 * robot.tau_max, 2.0 * robot.tau_max])
    clamped, flag = clamp_torque(robot, tau)
    assert flag.tolist() == [False, True]
    np.testing.assert_array_equal(clamped[1], robot.tau_max)


def test_wrong_state_width_is_refused():
    robot = load_robot("panda")
    with pytest.raises(ValueError, match="7 joints"):
        terms(robot, np.zeros((2, 6)), np.zeros((2, 6)))
    with pytest.raises(ValueError, match="shape|must both"):
        terms(robot, np.zeros((2, 7)), np.zeros((3, 7)))
