"""The mass-matrix sensitivity study and the gate's impact factors, from the robot model."""
import numpy as np

from golden.robot import load_robot
from golden.sensitivity import GATED, home_pose, impact_factors, mass_matrix_changes


def test_base_joint_leaves_the_mass_matrix_unchanged_and_changes_grow_with_the_step():
    robot = load_robot("panda")
    changes = mass_matrix_changes(robot)
    assert changes["abs"][0].max() < 1e-12                  # M does not depend on q1
    assert np.all(np.diff(changes["abs"][1:6], axis=1) > 0)  # bigger moves, bigger change
    middle = changes["rel_norm"][1:4, 0].min()               # joints 2-4 ...
    assert middle > changes["rel_norm"][[0, 6], 0].max()     # ... dominate joints 1 and 7


def test_impact_factors_are_within_5x_of_the_relative_change_of_M_at_the_home_pose():
    """The factor is a median over random states, the change is measured at one pose (home):
    nothing ties the two closer than their order of magnitude, so that is what is checked:
    within a factor 5 either way, for joints 2 and 4."""
    robot = load_robot("panda")
    factors = impact_factors(robot, states=32)
    assert set(factors) == set(GATED) and all(len(v) == robot.n for v in factors.values())
    assert factors["M"][0] < 1e-6 and factors["J"][0] > 0.1  # base joint: rotates J, not M
    q0 = home_pose(robot)
    zero = np.zeros(robot.n)
    from golden.tsctc import terms
    M0 = terms(robot, q0, zero).M
    step = 0.01
    for j in (1, 3):
        q = q0.copy(); q[j] += step
        change = np.linalg.norm(terms(robot, q, zero).M - M0) / np.linalg.norm(M0)
        assert 0.2 < change / (factors["M"][j] * step) < 5
