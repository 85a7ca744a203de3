"""The outside-check CLI: python -m sim.run dataflow on the Panda, a second arm and an arm whose
end-effector link shares its name with a joint (z1); python -m sim.run timeline."""
import subprocess
import sys

import numpy as np
import pytest

from golden.fixed.dataflow.top import SI_TOLERANCE
from golden.fixed.datapath.formats import FLAG_INPUT_SAT, FLAG_Q_CLAMPED
from golden.robot import load_robot
from sim.vectors import pinocchio_outputs

SEED = 4407


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "sim.run", "dataflow", *args],
                          capture_output=True, text=True)


@pytest.mark.parametrize("name,ee", [("ur5", None), ("panda", None),
                                     ("z1", "gripperStator")])   # z1: a joint named as the link
def test_cli_writes_si_outputs_cycles_and_flags(tmp_path, name, ee):
    robot = load_robot(name, ee)
    rng = np.random.default_rng(SEED)
    print(f"seed {SEED}")
    q, dq = robot.random_states(3, rng)
    q[2, 0] = 100.0                               # beyond the limit and the angle format
    np.savez(tmp_path / "in.npz", q=q, dq=dq)
    r = run_cli("--robot", name, *(["--ee-frame", ee] if ee else []), "--states",
                str(tmp_path / "in.npz"), "--out", str(tmp_path / "out.npz"), "--sim", "icarus")
    assert r.returncode == 0, r.stdout + r.stderr
    z = np.load(tmp_path / "out.npz")
    B, n = q.shape
    assert z["p"].shape == (B, 3) and z["R"].shape == (B, 3, 3) and z["dx"].shape == (B, 6)
    assert z["dJdq"].shape == (B, 6) and z["h"].shape == (B, n)
    assert z["cycles"].shape == (B,) and (z["cycles"] > 0).all()
    assert z["flags"][2] & FLAG_Q_CLAMPED and z["flags"][2] & FLAG_INPUT_SAT
    assert not z["flags"][:2].any()
    ref = pinocchio_outputs(robot, np.clip(q, robot.q_min, robot.q_max), dq)
    for k in ("p", "R", "dx", "dJdq", "h"):
        assert np.abs(z[k] - ref[k]).max() <= SI_TOLERANCE[k], k


def test_cli_rejects_bad_input_files_clearly(tmp_path):
    np.savez(tmp_path / "bad.npz", q=np.zeros((2, 7)))
    r = run_cli("--robot", "panda", "--states", str(tmp_path / "bad.npz"),
                "--out", str(tmp_path / "o.npz"))
    assert r.returncode != 0 and "q and dq" in r.stderr
    np.savez(tmp_path / "wide.npz", q=np.zeros((2, 6)), dq=np.zeros((2, 6)))
    r = run_cli("--robot", "panda", "--states", str(tmp_path / "wide.npz"),
                "--out", str(tmp_path / "o.npz"))
    assert r.returncode != 0 and "(B, 7)" in r.stderr
    r = run_cli("--robot", "no_such_arm", "--states", str(tmp_path / "wide.npz"),
                "--out", str(tmp_path / "o.npz"))
    assert r.returncode != 0 and "unknown robot" in r.stderr


def test_timeline_cli_prints_each_unit_the_latency_and_the_pacer():
    r = subprocess.run([sys.executable, "-m", "sim.run", "timeline"], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    from sim.timeline import TRACED
    lines = r.stdout.splitlines()
    for name in TRACED:
        assert any(line.startswith(name + " ") for line in lines), name
    assert "result valid at" in r.stdout and "bit-exact against the model: True" in r.stdout
    assert "pacer: force" in r.stdout
