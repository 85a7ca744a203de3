"""The numerics study's machinery: the fixed chain meets SPEC §4 on regular states, flags fire
at singular poses and on bad pivots, saturations are flagged, DSP counting, doc writing."""
from fractions import Fraction

import numpy as np
import pytest

from golden import numerics as nm
from golden.fixed.dataflow import top as dfm
from golden.fixed.datapath import reciprocal as recip
from golden.fixed.taskspace import control_step as ts
from golden.fixed.datapath.formats import FLAG_OVERFLOW, TORQUE
from golden.robot import load_robot
from golden.tsctc import terms

SEED = 11


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def study(panda):
    print(f"seed {SEED}")
    return nm.run_study(panda, 300, SEED)


def test_fixed_chain_meets_spec_on_regular_states(study):
    ok = study.sigma >= nm.SIGMA_OK
    assert ok.sum() > 100
    e = study.err_raw[ok]
    assert np.sqrt((e ** 2).mean()) <= nm.RMS_BOUND
    assert e.max() <= nm.MAX_BOUND
    assert not np.any(study.flags[ok] & ts.FLAG_NEAR_SINGULAR)


def test_bins_partition_the_states(study):
    rows = nm.bin_rows(study)
    assert sum(r["n"] for r in rows if not r["spec"]) == study.states
    spec = next(r for r in rows if r["spec"])
    assert spec["n"] == int((study.sigma >= nm.SIGMA_OK).sum())


def _chain(robot, q, dq, **kw):
    t = terms(robot, q, dq)
    df = dfm.run_dataflow(dfm.fixed_constants(robot), *dfm.quantize_states(q, dq)[:2])
    args = dict(p_d=t.p, R_d=t.R, dx_d=t.dx, ddx_d=np.zeros((len(q), 6)), kp=400.0, kv=40.0)
    args.update(kw)
    return ts.run_taskspace(robot, df, **args), t


def test_near_singular_flag_fires_and_torque_stays_bounded(panda):
    rng = np.random.default_rng(SEED)
    q, dq = panda.random_states(2000, rng)
    s = np.linalg.svd(terms(panda, q, dq).J, compute_uv=False)[:, -1]
    pick = np.argsort(s)[:5]                  # the five most singular states of the batch
    assert s[pick].max() < 0.005
    out, t = _chain(panda, q[pick], dq[pick], p_d=terms(panda, q[pick], dq[pick]).p + 0.05)
    assert np.all(out.flags & ts.FLAG_NEAR_SINGULAR)
    lim = ts.tau_limit(panda)
    assert np.all(np.abs(out.tau) <= lim)
    lam = np.stack([out.Lambda[:, k, k] for k in range(6)], -1).astype(float) * ts.LAMBDA.lsb
    assert lam.max() <= 1.0 / ts.DEFAULT_DAMPING ** 2 * 1.01   # bounded by the damping


def test_clamp_flag_and_overflow_flag(panda):
    q = np.array([panda.q_home])
    dq = np.zeros((1, panda.n))
    t = terms(panda, q, dq)
    out, _ = _chain(panda, q, dq, p_d=t.p + 0.5, kp=4000.0)    # 2000 m/s^2 commanded
    assert out.flags[0] & FLAG_OVERFLOW                          # u saturated, flagged
    assert out.flags[0] & ts.FLAG_TAU_CLAMPED
    assert np.all(np.abs(out.tau) <= ts.tau_limit(panda))
    assert np.abs(out.tau_raw).max() <= TORQUE.max_int


def test_pivot_flag_on_indefinite_matrix():
    from golden.fixed.datapath.program import execute
    from golden.fixed.datapath.program import unpack_reciprocal
    prog, L, r = ts.ldlt_program(3, ts.MASS_TS, ts.L_M)
    one = 1 << ts.MASS_TS.frac
    A = [np.array([[one, 0, 0], [0, one, 0], [0, 0, one]], dtype=object),
         np.array([[one, 2 * one, one], [2 * one, one, one], [one, one, one]], dtype=object)]
    regs = {f"A_{i}_{j}": np.array([int(a[i, j]) for a in A], dtype=np.int64)
            for i in range(3) for j in range(i + 1)}
    events = {}
    regs, sat = execute(prog, regs, 2, events=events)
    assert list(events["pivot"]) == [False, True]                   # second pivot is -3
    mant, expo = unpack_reciprocal(regs[r[0]])
    assert mant[0] == 1 << recip.MANT_FRAC and expo[0] == 0          # 1/1, exact
    mant, expo = unpack_reciprocal(regs[r[1]])
    value = Fraction(int(mant[1])) * Fraction(2) ** (int(expo[1]) - recip.MANT_FRAC)
    assert value == 1 << ts.MASS_TS.frac                             # pivot -3 -> one LSB
    assert sat[1] and not sat[0]                                    # L_32 saturated, flagged
    assert regs[L[2][1]][1] in (ts.L_M.max_int, ts.L_M.min_int)


def test_times_reciprocal_rounds_and_shifts_like_a_division():
    from golden.fixed.datapath.program import UnitBuilder, execute
    rng = np.random.default_rng(SEED + 5)
    print(f"seed {SEED + 5}")
    fa, fy = ts.A_TS, ts.L_A
    b = UnitBuilder({"x": fa, "a": fa})
    b.recip("r", "x")
    b.stmt("y", fy, [("a", "r")])
    x = np.array([int(v) for v in rng.integers(1, 1 << 40, 200)], dtype=np.int64)
    a = np.array([int(v) for v in rng.integers(-(1 << 40), 1 << 40, 200)], dtype=np.int64)
    regs, sat = execute(b.program(["y"]), {"x": x, "a": a}, len(x))
    checked = 0
    for ai, xi, yi, si in zip(a, x, regs["y"], sat):
        exact = Fraction(int(ai) << fy.frac, int(xi))
        if abs(exact) >= fy.max_int:
            assert si                                               # saturated, flagged
            continue
        assert abs(int(yi) - exact) <= Fraction(1, 2) + abs(exact) / (1 << 33)
        checked += 1
    assert checked > 50


def test_reciprocal_is_the_only_product_of_its_statement():
    from golden.fixed.datapath.program import UnitBuilder
    b = UnitBuilder({"x": ts.A_TS, "a": ts.A_TS})
    b.recip("r", "x")
    with pytest.raises(ValueError, match="only product"):
        b.stmt("y", ts.L_A, [("a", "r"), ("a", "a")])


def test_dsp_cost_matches_device_facts():
    # REFERENCES.md: a 32x32 signed multiply maps to 4 DSP48E1, 25x18 to one
    assert nm.dsp_cost(25, 18) == 1
    assert nm.dsp_cost(18, 25) == 1
    assert nm.dsp_cost(32, 32) == 4
    assert nm.dsp_cost(26, 18) == 2


def test_write_doc_replaces_only_the_generated_section(tmp_path):
    doc = tmp_path / "N.md"
    doc.write_text(f"# hand\nkeep me\n{nm.BEGIN}\nold\n{nm.END}\ntail\n")
    nm.write_doc(f"{nm.BEGIN}\nnew\n{nm.END}", doc)
    text = doc.read_text()
    assert "keep me" in text and "tail" in text and "new" in text and "old" not in text


def test_jacobian_unit_with_a_general_axis(panda):
    # the column-select shortcut only applies to +-e_k axes; a tilted axis takes the MAC path
    import dataclasses
    from golden.fixed.datapath.formats import JACOBIAN, ROT
    axis = panda.axis.copy()
    axis[2] = np.array([0.0, 0.6, 0.8])
    robot = dataclasses.replace(panda, axis=axis)
    assert ts._axis_kind(axis[2]) is None
    rng = np.random.default_rng(SEED + 3)
    q, dq = robot.random_states(50, rng)
    t = terms(robot, q, dq)
    df = nm.rounded_dataflow(robot, q, dq, t)
    out = ts.run_taskspace(robot, df, t.p, t.R, t.dx, np.zeros((50, 6)), 400.0, 40.0)
    J = out.si()["J"]
    # the axis enters as IMM_BITS immediates (golden.fixed.datapath.program.const_frac): their
    # quantisation error moves z by at most sum_c |err_c| (|R_rc| <= 1)
    from golden.fixed.datapath.formats import CONST_GUARD
    from golden.fixed.datapath.program import const_frac
    f = [const_frac(a, ROT.frac + CONST_GUARD - ROT.frac) for a in axis[2]]
    z_err = sum(abs(round(a * 2.0 ** fc) / 2.0 ** fc - a) for a, fc in zip(axis[2], f))
    # worst case otherwise: inputs rounded to ROT / POS (half an lsb each, two products per
    # entry, levers <= 1.3 m), z rounded once on the MAC path, J rounded once: 3.3 JACOBIAN
    # lsb; the axis error reaches J_lin through two products with levers <= 1.3 m
    assert np.abs(J[:, :3] - t.J[:, :3]).max() <= 4 * JACOBIAN.lsb + 2 * 1.3 * z_err
    assert np.abs(J[:, 3:] - t.J[:, 3:]).max() <= 2 * ROT.lsb + z_err
    assert not out.sat_by


def test_study_command_runs_and_reports_the_spec_verdict(capsys):
    rc = nm.main(["--states", "200", "--seed", str(SEED), "--no-write", "--no-ablation"])
    out = capsys.readouterr().out
    assert rc == 0
    assert f"seed {SEED}" in out and "SPEC §4 (sigma_min(J) >= 0.05)" in out
    assert "N m (bound 0.01): MET." in out
    assert "| ts_lambda |" in out and "| rot |" in out          # both format tables rendered


def test_a_light_wrist_arm_gets_its_own_formats_and_meets_spec(tmp_path):
    # min eigenvalue of M about 1e-4 kg m^2, J M^-1 J^T up to ~7e3 (the Panda's: 151): with
    # the table's words it saturates everywhere; sized from its own URDF it meets SPEC §4
    from sim.vectors import light_wrist_urdf
    robot = load_robot(light_wrist_urdf(tmp_path), ee_frame="panda_hand_tcp")
    sized = ts.build_program(robot).sized
    assert sized["ts_lambda_inv"].frac < ts.A_TS.frac          # more integer bits for A
    st = nm.run_study(robot, 400, SEED)
    spec = next(r for r in nm.bin_rows(st) if r["spec"])
    assert spec["n"] > 100 and spec["rms"] <= nm.RMS_BOUND and spec["max"] <= nm.MAX_BOUND
    assert not st.sat_by


def test_an_arm_no_word_can_hold_is_refused_with_the_word_named(tmp_path):
    from sim.vectors import light_wrist_urdf
    robot = load_robot(light_wrist_urdf(tmp_path, scale=1e-6), ee_frame="panda_hand_tcp")
    with pytest.raises(ValueError, match=r"task-space word ts_\w+ would need \d+ more integer"):
        ts.build_program(robot)


def test_the_panda_keeps_the_table_but_for_a_few_integer_bits(panda):
    sized = ts.build_program(panda).sized
    assert all(ts.TS_FORMATS[k].frac - f.frac <= 2 for k, f in sized.items())
