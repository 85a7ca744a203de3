"""Corki-ADAP adaptive length (policy/waypoints.py) on hand-built trajectories."""
import numpy as np
import pytest

from policy.waypoints import adaptive_length, flop_count

X = np.array([1.0, 0.0, 0.0])
Y = np.array([0.0, 1.0, 0.0])
OPEN = np.ones(9)


def line(n=9, step=X):
    return np.arange(1, n + 1)[:, None] * step[None, :]


def reference(points, gripper, d):
    """Sequential Algorithm 1 with explicit angles and distances, counting FLOPs as it goes."""
    n = len(points)
    state = gripper > (0.0 if np.any(gripper < 0) else 0.5)
    flops = [0]

    def dot(a, b):
        flops[0] += 5
        return float(a @ b)
    for j in range(n - 1):                       # candidate P = point j + 1 (1-based)
        if state[j] != state[j + 1]:
            return j + 1, flops[0]
        c = points[j]
        cc = dot(c, c)
        for k in range(j):
            u = points[k]
            if cc == 0:
                if dot(u, u) > d * d:
                    return j + 1, flops[0]
                continue
            uc = dot(u, c)
            angle_a = np.degrees(np.arccos(np.clip(uc / np.sqrt(dot(u, u) * cc + 1e-300), -1, 1)))
            pa, pu = -c, u - c
            angle_p = np.degrees(np.arccos(np.clip(dot(pa, pu) / np.sqrt(
                dot(pa, pa) * dot(pu, pu) + 1e-300), -1, 1))) if np.any(pu) else 0.0
            dist = np.linalg.norm(np.cross(u, c)) / np.sqrt(cc)
            if angle_a > 90 or angle_p > 90 or dist > d:
                return j + 1, flops[0]
    return n, flops[0]


def test_straight_line_takes_everything():
    assert adaptive_length(line(), OPEN, 0.5) == 9


def test_no_motion_takes_everything():
    assert adaptive_length(np.zeros((9, 3)), OPEN, 0.5) == 9


def test_single_point():
    assert adaptive_length(line(1), np.ones(1), 0.5) == 1


def test_right_angle_turn_ends_just_after_the_corner():
    pts = np.concatenate([line(5), 5 * X + line(4, Y)])         # corner after step 5
    # candidate 6: point 5 is at distance 5/sqrt(26) = 0.98 > 0.5 from chord A-P6
    assert adaptive_length(pts, OPEN, 0.5) == 6
    # a looser threshold sees the corner later
    assert adaptive_length(pts, OPEN, 1.2) == 7


def test_reversal_violates_the_end_angle():
    pts = np.concatenate([line(4), 4 * X - line(5) * 0.5])     # forward, then back
    # candidate 5 is at 3.5 X: point 4 (4 X) lies beyond it, the angle at P is 180 degrees
    n = adaptive_length(pts, OPEN, 100.0)                       # distance test disabled
    assert n == 5
    assert reference(pts, OPEN, 100.0)[0] == 5


def test_going_back_to_start_compares_distance_to_start():
    back = np.zeros((9, 3))
    back[0] = 0.2 * Y           # one step out, then back at the start for good
    # candidate 2 sits at the origin (no chord): point 1 is 0.2 from A
    assert adaptive_length(back, OPEN, 0.1) == 2
    assert adaptive_length(back, OPEN, 0.5) == 9


def test_gripper_change_ends_before_it():
    g = OPEN.copy()
    g[5:] = -1                  # open after steps 1..5, closed from step 6
    assert adaptive_length(line(), g, 0.5) == 5
    probs = np.where(g > 0, 0.9, 0.2)   # probabilities are binarised at 0.5
    assert adaptive_length(line(), probs, 0.5) == 5
    assert adaptive_length(line(), np.full(9, 0.6), 0.5) == 9


def test_small_wiggle_under_threshold_is_ignored():
    pts = line() + 0.2 * np.sin(np.arange(9))[:, None] * Y
    assert adaptive_length(pts, OPEN, 0.5) == 9
    assert adaptive_length(pts, OPEN, 0.05) < 9


def test_matches_sequential_reference_and_flop_budget():
    rng = np.random.default_rng(12345)
    print("seed 12345")
    worst = 0
    for trial in range(300):
        steps = rng.normal(0, 1, (9, 3)) * rng.uniform(0.05, 1.0) + rng.normal(0, 1, 3)
        pts = np.cumsum(steps, axis=0)
        g = np.where(rng.random(9) < 0.05, -1.0, 1.0)
        d = rng.uniform(0.1, 1.5)
        n_ref, flops = reference(pts, g, d)
        assert adaptive_length(pts, g, d) == n_ref, trial
    # the documented count of the sequential algorithm, worst case (nothing ends early)
    assert flop_count(9) == 9 * 5 + 8 + 28 * 11 + 8
    assert flop_count(9) < 500


@pytest.mark.parametrize("points, gripper, d, match", [
    (np.zeros((9, 2)), OPEN, 0.5, "points must be"),
    (np.zeros((9, 3)), np.ones(8), 0.5, "gripper must be"),
    (np.full((9, 3), np.nan), OPEN, 0.5, "finite"),
    (np.zeros((9, 3)), OPEN, 0.0, "threshold"),
    (np.zeros((9, 3)), OPEN, np.inf, "threshold"),
])
def test_bad_input_is_refused(points, gripper, d, match):
    with pytest.raises(ValueError, match=match):
        adaptive_length(points, gripper, d)
