"""The bit-accurate fixed model against the float golden and Pinocchio; formats; bad input."""
import math

import numpy as np
import pytest

from golden.fixed.datapath import sincos
from golden.fixed.dataflow.top import (SI_TOLERANCE, fixed_constants, input_stage, quantize_states,
                                   run_dataflow, to_si)
from golden.fixed.datapath.formats import (ANGLE, FLAG_DQ_CLAMPED, FLAG_INPUT_SAT, FLAG_OVERFLOW,
                                  FLAG_Q_CLAMPED, FORMATS, ROT, TRIG, WORD_MAX, QFormat)
from golden.fixed.datapath.program import UnitBuilder, execute
from golden.robot import load_robot
from golden.tsctc import link_pass
from golden.fixed.dataflow import pose
from sim.vectors import edge_states, general_arm_urdf, pinocchio_outputs

SEED = 4402
ROBOTS = ["panda", "ur5", "general"]     # general: not axis-aligned (R_rel sent as nine words)


def _robot(name, tmp_path_factory):
    if name == "general":
        return load_robot(general_arm_urdf(tmp_path_factory.mktemp("urdf")),
                          ee_frame="panda_hand_tcp")
    return load_robot(name)


@pytest.fixture(scope="module", params=ROBOTS)
def batch(request, tmp_path_factory):
    robot = _robot(request.param, tmp_path_factory)
    rng = np.random.default_rng(SEED)
    print(f"seed={SEED} robot={robot.name}")
    q, dq = robot.random_states(1000, rng)
    (eq, edq), _ = edge_states(robot)
    q, dq = np.concatenate([q, eq]), np.concatenate([dq, edq])
    qf, dqf, flags = quantize_states(q, dq)
    out = run_dataflow(fixed_constants(robot), qf, dqf)
    return robot, q, dq, out, pinocchio_outputs(robot, q, dq)


@pytest.mark.parametrize("name", ["p", "R", "dx", "dJdq", "h"])
def test_fixed_model_matches_pinocchio_within_stated_tolerance(batch, name):
    robot, q, dq, out, ref = batch
    err = np.abs(to_si(out)[name] - ref[name]).max()
    print(f"{robot.name} {name}: max abs err {err:.3g} (tolerance {SI_TOLERANCE[name]:g})")
    assert err <= SI_TOLERANCE[name]


def test_fixed_link_poses_match_the_float_link_pass(batch):
    robot, q, dq, out, _ = batch
    lp = link_pass(robot, q, dq)
    si = to_si(out)
    assert np.abs(si["link_R"] - lp.R).max() <= SI_TOLERANCE["R"]
    assert np.abs(si["link_p"] - lp.p).max() <= SI_TOLERANCE["p"]


def test_only_axis_aligned_robots_send_sin_cos_instead_of_the_relative_rotation(batch):
    robot = batch[0]
    words = list(pose.rotation_words(robot))
    if robot.name == "general_arm":
        assert pose.rotation_aliases(robot) is None and len(words) == 9
        assert any(s.dst.startswith("Rr") for s in fixed_constants(robot).units["pose"]
                   .programs[2].stmts)
    else:
        assert words == ["s", "c"]
        # every entry of every link is 0, +-1, +-sin or +-cos: no statement computes one
        assert not any(s.dst.startswith("Rr") for p in fixed_constants(robot).units["pose"]
                       .programs for s in p.stmts)


def test_states_within_limits_raise_no_flag(batch):
    robot, q, dq, out, _ = batch
    assert not out["flags"].any()


def test_cordic_error_over_the_whole_angle_range():
    x = np.linspace(-2 * math.pi, 2 * math.pi, 200001)
    qf, _ = ANGLE.to_fixed(x)
    s, c = sincos.sincos(qf)
    err = max(np.abs(TRIG.to_float(s) - np.sin(x)).max(), np.abs(TRIG.to_float(c) - np.cos(x)).max())
    print(f"CORDIC max error {err:.3g}")
    assert err < 2e-8


def test_qformat_rounds_and_flags_saturation():
    f = QFormat("t", 28)
    ints, sat = f.to_fixed([1.0, -1.0, 2.0 ** -29 * 3, 1e9, -1e9, float("nan")])
    assert list(ints[:3]) == [1 << 28, -(1 << 28), 2]
    assert list(sat) == [False, False, False, True, True, True]
    assert ints[3] == f.max_int and ints[4] == f.min_int
    assert all(g.width == 32 and 0 < g.frac < 31 for g in FORMATS.values())


def test_program_rounds_half_up_once_and_saturates_with_flag():
    b = UnitBuilder({"x": ROT, "y": ROT})
    b.stmt("z", ROT, [("x", "y"), ("x", 0.5), (0.25, 1.0)])
    prog = b.program(["z"])
    X = np.array([1 << 29, 3, -(1 << 30), WORD_MAX], dtype=np.int64)
    Y = np.array([1 << 29, 1, 1 << 30, WORD_MAX], dtype=np.int64)
    regs, sat = execute(prog, {"x": X, "y": Y}, 4)
    exact = [(int(x) * int(y) / 2 ** 60 + int(x) / 2 ** 30 * 0.5 + 0.25) for x, y in zip(X, Y)]
    want = [min(WORD_MAX, math.floor(e * 2 ** 30 + 0.5)) for e in exact]
    assert list(regs["z"]) == want
    assert list(sat) == [False, False, False, True]


def test_zero_constants_are_dropped_and_known_symbols_folded():
    b = UnitBuilder({"x": ROT}, known={"k": 0.0})
    b.stmt("z", ROT, [("x", 0.0), ("k", "x"), ("x", 1.0)])
    prog = b.program(["z"])
    assert len(prog.stmts[0].terms) == 1


def test_out_of_limit_states_are_clamped_and_flagged():
    robot = load_robot("panda")
    K = fixed_constants(robot)
    _, (bq, bdq) = edge_states(robot)
    qf, dqf, host = quantize_states(bq, bdq)
    out = run_dataflow(K, qf, dqf)
    assert (out["flags"][:3] & FLAG_Q_CLAMPED).all()
    assert (out["flags"][3:] & FLAG_DQ_CLAMPED).all()
    assert host[-1] & FLAG_INPUT_SAT and not host[:-1].any()
    # Clamped means: the same result as the state moved onto the limits.
    qc, dqc, _ = input_stage(K, qf, dqf)
    clean = run_dataflow(K, qc, dqc)
    for k in ("p", "R", "dx", "dJdq", "h"):
        assert np.array_equal(out[k], clean[k])
    assert not (out["flags"] & FLAG_OVERFLOW).any()
    lim = np.clip(bq, robot.q_min, robot.q_max)
    assert np.all(ANGLE.to_float(out["q_clamped"]) <= robot.q_max + ANGLE.lsb / 2)
    assert np.all(ANGLE.to_float(out["q_clamped"]) >= robot.q_min - ANGLE.lsb / 2)
    assert np.abs(ANGLE.to_float(out["q_clamped"]) - lim).max() < 1e-8
