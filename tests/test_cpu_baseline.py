"""The CPU baseline (golden/cpu_baseline.py): the C++ Pinocchio step compiles from the wheels'
headers and computes the golden model's torques (the timing itself is `make bench`)."""
import shutil

import numpy as np
import pytest

from golden.robot import load_robot


@pytest.mark.skipif(shutil.which("g++") is None, reason="needs g++")
def test_cpp_step_computes_the_golden_torques():
    from golden.cpu_baseline import DAMPING, KP, KV, run_cpp, states
    from golden.tsctc import control
    robot = load_robot("panda")
    s = states(robot, 200, seed=5)
    tau, ns = run_cpp(robot, s)
    ref = control(robot, s["q"], s["dq"], s["p_d"], s["R_d"], s["dx_d"], s["ddx_d"], KP, KV,
                  DAMPING)
    assert np.abs(tau - ref).max() < 1e-9 * np.abs(ref).max()
    assert ns.shape == (200,) and np.all(ns > 0)
