"""The closed loop (sim/closed_loop.py): the fixed model stepped one call at a time is the
batch model, the RTL in the loop is bit-exact with it over a whole episode (segments
switching, gate on, rate limit), the float and fixed controllers track alike, and the
command line refuses bad input with one line."""
import numpy as np
import pytest

pytest.importorskip("mujoco")

from golden.robot import load_robot  # noqa: E402
from sim.closed_loop import Episode, main, metrics, run  # noqa: E402
from sim.runner import available_simulators  # noqa: E402
from sim.trajectories import circle  # noqa: E402

SIMS = available_simulators()
OUT_KEYS = {"t": (), "q": ("n",), "dq": ("n",), "tau": ("n",), "p": (3,), "p_d": (3,),
            "flags": (), "cycles": (), "updated": (3,)}


def _episode(robot, controller, steps_s=0.6, **kw):
    segs = circle(robot, radius=0.02, period=steps_s, segment=0.1)
    return Episode(robot=robot.name, segments=np.array([s.to_array() for s in segs]),
                   controller=controller, **kw)


def test_fixed_model_one_step_per_call_equals_the_batch_model():
    from golden.fixed.taskspace.control_step import Carry
    from sim.step import model_step, smooth_words
    robot = load_robot("panda")
    for opts in (dict(gate_on=True, threshold=0.005, rate_limit=1.0), dict(rate_limit=0.5)):
        words = smooth_words(robot, 30, **opts)
        _, batch = model_step(robot, words)
        carry, B = Carry(robot.n), len(words["q"])
        for b in range(B):
            one = {k: v[b:b + 1] if isinstance(v, np.ndarray) and v.ndim and len(v) == B
                   and k not in ("kp", "kv") else v for k, v in words.items()}
            _, out = model_step(robot, one, carry)
            assert np.array_equal(out.tau[0], batch.tau[b]), (opts, b)
            assert out.flags[0] == batch.flags[b] and out.updated[0] == batch.updated[b]
        assert np.any(batch.flags & (1 << 7)), "the rate limit never acted: vacuous"


@pytest.mark.skipif("verilator" not in SIMS, reason="needs Verilator")
def test_rtl_in_the_loop_is_bit_exact_with_the_fixed_model_over_an_episode():
    robot = load_robot("panda")
    kw = dict(gate=True, threshold=0.02, law="joint-bias", rate_limit=2.0, seed=7, pause=0.1)
    # 0.5 s: five segments, 501 steps (the whole circle is in the slow set)
    fixed = run(_episode(robot, "fixed", 0.5, **kw))
    rtl = run(_episode(robot, "rtl", 0.5, sim="verilator", **kw))
    assert len(rtl["t"]) >= 500
    for k in ("q", "dq", "tau", "flags", "updated", "p_d", "R_d"):
        assert np.array_equal(rtl[k], fixed[k]), k
    skipped = 1 - rtl["updated"].mean(axis=0)
    assert np.all(skipped > 0.1), f"the gate skipped too little to test reuse: {skipped}"
    assert rtl["cycles"].min() > 0 and rtl["cycles"].max() > rtl["cycles"].min()


@pytest.mark.slow
@pytest.mark.parametrize("sim", [s for s in ("icarus", "verilator") if s in SIMS])
def test_rtl_in_the_loop_is_bit_exact_over_a_whole_circle(sim):
    robot = load_robot("panda")
    kw = dict(gate=True, threshold=0.01, law="paper", kn=10.0, seed=3, pause=0.2)
    steps_s = 0.2 if sim == "icarus" else 2.4          # Icarus: ~4 s a step
    fixed = run(_episode(robot, "fixed", steps_s, **kw))
    rtl = run(_episode(robot, "rtl", steps_s, sim=sim, **kw))
    for k in ("q", "tau", "flags", "updated"):
        assert np.array_equal(rtl[k], fixed[k]), k


def test_float_and_fixed_controllers_track_alike():
    robot = load_robot("panda")
    gold = metrics(run(_episode(robot, "golden", law="joint-bias")))
    fix = metrics(run(_episode(robot, "fixed", law="joint-bias")))
    assert gold["pos_rmse_mm"] < 0.5 and not gold["flags"]
    assert abs(fix["pos_rmse_mm"] - gold["pos_rmse_mm"]) < 1e-3 * max(gold["pos_rmse_mm"], 1)
    assert abs(fix["ori_rmse_mrad"] - gold["ori_rmse_mrad"]) < 1e-2


def test_the_circle_starts_at_the_start_pose_at_rest():
    from golden.tsctc import pose
    robot = load_robot("panda")
    seg = circle(robot)[0]
    sp = seg.evaluate(0.0)
    p, R = pose(robot, robot.q_home)
    assert np.abs(sp.p[0] - p).max() < 1e-12 and np.abs(sp.dx[0]).max() < 1e-12
    assert np.abs(sp.R[0] - R).max() < 1e-12


def test_command_line_writes_the_documented_arrays(tmp_path):
    from golden.trajectory import save_segments
    robot = load_robot("panda")
    save_segments(tmp_path / "seg.npz", circle(robot, radius=0.01, period=0.2, segment=0.1))
    assert main(["--robot", "panda", "--segments", str(tmp_path / "seg.npz"),
                 "--controller", "golden", "--out", str(tmp_path / "out.npz")]) == 0
    out = np.load(tmp_path / "out.npz")
    K = len(out["t"])
    assert K == 201
    for k, shape in OUT_KEYS.items():
        assert out[k].shape == (K, *[robot.n if s == "n" else s for s in shape]), k


@pytest.mark.parametrize("args, says", [
    (["--segments", "missing.npz"], "cannot read segments"),
    (["--segments", "text.npz"], "not an .npz of segments"),
    (["--kp", "nan"], "--kp must be finite"),
    (["--q0", "0,1"], "--q0 must be 7"),
    (["--q0", "0,0,0,0,0,0,0"], "outside the joint limits"),
    (["--gate", "on"], "the gate exists in the fixed model"),
    (["--threshold", "0.1"], "--threshold needs --gate on"),
    (["--damping", "5"], "damping"),
    (["--robot", "no_such_arm"], "unknown robot"),
])
def test_command_line_refuses_bad_input_with_one_line(args, says, tmp_path, capsys):
    from golden.trajectory import save_segments
    robot = load_robot("panda")
    seg = tmp_path / "seg.npz"
    save_segments(seg, circle(robot, radius=0.01, period=0.2, segment=0.1))
    (tmp_path / "text.npz").write_text("a text file named .npz")
    base = {"--robot": "panda", "--segments": str(seg), "--controller": "golden",
            "--out": str(tmp_path / "out.npz")}
    for k, v in zip(args[::2], args[1::2]):
        base[k] = v if k != "--segments" else str(tmp_path / v)
    argv = [x for kv in base.items() for x in kv] + [a for a in args if a.startswith("--")
                                                    and a not in base][:0]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0], err
    assert not (tmp_path / "out.npz").exists()


@pytest.mark.parametrize("arm", ["ur5", "general"])
def test_other_arms_close_the_loop_with_the_fixed_model(arm, tmp_path):
    """Formats and lanes come from the robot: the UR5 (a pose off its stretched-out
    singularity) and the tilted-axis arm track a circle with the fixed model as well as the
    float controller does, with no flag raised."""
    from sim.vectors import general_arm_urdf
    robot = (load_robot(general_arm_urdf(tmp_path), ee_frame="panda_hand_tcp")
             if arm == "general" else load_robot(arm))
    q0 = robot.q_home + (np.array([0, -0.8, 1.6, -0.8, 0.5, 0]) if arm == "ur5" else 0)
    segs = circle(robot, q0, radius=0.02, period=0.3, segment=0.1)
    kw = dict(robot=str(robot.urdf) if arm == "general" else arm, q0=q0,
              ee_frame=robot.ee_frame, law="joint-bias",
              segments=np.array([s.to_array() for s in segs]))
    gold = metrics(run(Episode(controller="golden", **kw)))
    fix = metrics(run(Episode(controller="fixed", **kw)))
    assert not fix["flags"], fix["flags"]
    assert gold["pos_rmse_mm"] < 0.5
    assert abs(fix["pos_rmse_mm"] - gold["pos_rmse_mm"]) < 1e-2 * max(gold["pos_rmse_mm"], 0.01)
