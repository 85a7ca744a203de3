"""The policy in the loop: its plans executed by the controller on the MuJoCo plant
(sim/policy_loop.py)."""
import numpy as np
import pytest

from golden.robot import load_robot
from golden.trajectory import WIDTH
from sim import closed_loop, policy_loop

SEED = 13
FRAMES = 12


@pytest.fixture(scope="module")
def setup(tiny_policy):
    ds, model = tiny_policy(SEED)
    return ds, model, load_robot("panda")


def episode(controller="golden"):
    return closed_loop.Episode(robot="panda", segments=np.zeros((0, WIDTH)),
                               controller=controller, law="joint-bias")


def run_one(setup, controller="golden", scene=1):
    ds, model, robot = setup
    res, ex, rollouts = policy_loop.evaluate_split(model, ds, [scene], robot, episode(controller),
                                                   seed=SEED, max_steps=FRAMES)
    return res, ex, rollouts


def test_start_angles_put_the_tool_on_the_demonstrations_start_pose(setup):
    from golden.tsctc import orientation_error, pose
    ds, _, robot = setup
    q0 = policy_loop.start_angles(robot, ds.init_p, ds.init_R)
    p, R = pose(robot, q0)
    assert np.all(np.linalg.norm(p - ds.init_p, axis=1) <= policy_loop.IK_TOL)
    assert np.all(np.linalg.norm(orientation_error(R, ds.init_R), axis=1) <= policy_loop.IK_TOL)
    assert np.all((q0 >= robot.q_min) & (q0 <= robot.q_max))


def test_an_unreachable_start_pose_is_refused_by_name(setup):
    _, _, robot = setup
    with pytest.raises(ValueError, match="cannot reach start pose 0"):
        policy_loop.start_angles(robot, np.array([[3.0, 0.0, 0.3]]), np.eye(3)[None])


def test_each_plan_is_one_segment_from_the_tool_pose_to_the_next_plan(setup):
    res, ex, (kin, dyn) = run_one(setup)
    sc = ex.scenes[0]
    assert len(sc.segments) == dyn.inferences[0] >= 2
    for a, b in zip(sc.segments[:-1], sc.segments[1:]):
        assert a.t_end == pytest.approx(b.t0, abs=1e-12)    # the next plan starts as one ends
    # frame f's ticks are ceil(f * 1000 / 30) ..: 12 frames are 400 ticks
    assert len(sc.record.lists["q"]) == ex.tick_of(FRAMES) == 400
    assert np.array_equal(sc.record.lists["q"][0], policy_loop.start_angles(
        setup[2], setup[0].init_p[[1]], setup[0].init_R[[1]])[0])


def test_the_world_tool_is_the_plants_tool(setup):
    from golden.tsctc import pose
    res, ex, (kin, dyn) = run_one(setup)
    p_end, _ = pose(setup[2], ex.scenes[0].plant.q)
    assert np.array_equal(dyn.positions[0, FRAMES], p_end)
    # the exact plant follows the plans: the tool path stays within millimetres of the
    # kinematic world's (where the tool is exactly where the actions say)
    gap = np.linalg.norm(dyn.positions[0, :FRAMES + 1] - kin.positions[0, :FRAMES + 1], axis=1)
    assert gap.max() < 5e-3
    assert res["plant"]["tracking_pos_rmse_mm"] < 2.0


def replay(setup, controller, tmp_path):
    """Run scene 1 in the loop with `controller`, record it, replay its segments from its q0
    through sim.closed_loop -> (the record, the replay)."""
    import asyncio
    _, ex, _ = run_one(setup, controller)
    path, = policy_loop.record(ex, tmp_path, "test", [1])
    rec = np.load(path)
    ep = closed_loop.Episode(robot="panda", segments=rec["segments"], controller=controller,
                             law="joint-bias", q0=rec["q0"])
    robot = setup[2]
    make = {"golden": closed_loop.GoldenController, "fixed": closed_loop.FixedController}
    return rec, asyncio.run(closed_loop.run_episode(ep, robot, make[controller](robot, ep)))


def test_replaying_the_recorded_segments_reproduces_the_episode_bit_for_bit(setup, tmp_path):
    """The argument for the RTL in the policy's loop: the segments depend on the plant's path
    only, so replaying them (sim.closed_loop, where --controller rtl is bit-exact with fixed)
    from q0 gives the same path."""
    rec, again = replay(setup, "golden", tmp_path)
    for name in ("q", "dq", "tau", "p_d"):
        assert np.array_equal(again[name][:len(rec["q"])], rec[name]), name


@pytest.mark.slow
def test_the_fixed_controller_in_the_loop_replays_bit_for_bit(setup, tmp_path):
    rec, again = replay(setup, "fixed", tmp_path)
    for name in ("q", "dq", "tau", "flags", "updated"):
        assert np.array_equal(again[name][:len(rec["q"])], rec[name]), name


@pytest.mark.parametrize("extra, message", [
    (["--kp", "nan"], "--kp must be finite"),
    (["--gate", "on", "--threshold", "0.01"], "needs --controller fixed"),
    (["--per-family", "0"], "--per-family must be >= 1"),
    (["--max-steps", "0"], "--max-steps must be >= 1"),
])
def test_bad_options_are_refused_in_one_line(tmp_path, capsys, extra, message):
    assert policy_loop.main(["--checkpoint", str(tmp_path / "none.pt")] + extra) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_a_file_that_is_not_a_checkpoint_is_refused_in_one_line(tmp_path, capsys):
    bad = tmp_path / "model.pt"
    bad.write_text("not a checkpoint")
    assert policy_loop.main(["--checkpoint", str(bad), "--data", str(tmp_path / "d.npz")]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot load a checkpoint" in err and len(err.splitlines()) == 1


def test_the_study_reads_a_recorded_scene_as_its_trajectory(setup, tmp_path, capsys):
    from sim import study
    _, ex, _ = run_one(setup)
    path, = policy_loop.record(ex, tmp_path, "test", [1])
    segments, q0 = study.trajectory(setup[2], study.POLICY + str(path))
    assert np.array_equal(segments, np.array([s.to_array() for s in ex.scenes[0].segments]))
    assert np.array_equal(q0, ex.scenes[0].record.lists["q"][0])
    not_a_scene = tmp_path / "segments_only.npz"
    np.savez(not_a_scene, segments=segments)
    assert study.main(["--scene", str(not_a_scene)]) == 2
    assert "not a sim.policy_loop --record scene" in capsys.readouterr().err
