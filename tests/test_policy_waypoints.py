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


def counted_algorithm(points, gripper, d):
    """(steps, FLOPs executed): sequential Algorithm 1 in the division-free form of
    policy/waypoints.py's docstring, written out scalar by scalar, every floating-point +, -, *
    and comparison counted as it is executed (comparisons short-circuit; each |p|^2 is computed
    once, when a point is first needed; the gripper prediction is binarised beforehand, as
    CALVIN's +-1 needs no arithmetic)."""
    n = len(points)
    state = gripper > (0.0 if np.any(gripper < 0) else 0.5)
    flops = 0

    def op(value):
        nonlocal flops
        flops += 1
        return value

    def dot(a, b):
        return op(op(op(a[0] * b[0]) + op(a[1] * b[1])) + op(a[2] * b[2]))

    norms = {}

    def norm2(k):
        if k not in norms:
            norms[k] = dot(points[k], points[k])
        return norms[k]

    d2 = op(d * d)
    for j in range(n - 1):                       # candidate P = point j + 1 (1-based)
        if op(state[j] != state[j + 1]):
            return j + 1, flops
        c = points[j]
        cc = norm2(j)
        d2cc = op(d2 * cc)
        line = op(cc > 0.0)
        for k in range(j):
            uu = norm2(k)
            if line:
                uc = dot(points[k], c)
                if (op(uc < 0.0) or op(uc > cc)
                        or op(op(op(uu * cc) - op(uc * uc)) > d2cc)):
                    return j + 1, flops
            elif op(uu > d2):
                return j + 1, flops
    return n, flops


def test_matches_sequential_references_and_executed_flops_stay_under_500():
    """adaptive_length == the angle-and-distance reference and the counted division-free loop
    on 300 seeded random trajectories; the FLOPs that loop executes, worst case a straight line
    (no candidate ends it, every pair is tested), stay under the paper's 500 for N = 9."""
    rng = np.random.default_rng(12345)
    print("seed 12345")
    counts = []
    for trial in range(300):
        steps = rng.normal(0, 1, (9, 3)) * rng.uniform(0.05, 1.0) + rng.normal(0, 1, 3)
        pts = np.cumsum(steps, axis=0)
        g = np.where(rng.random(9) < 0.05, -1.0, 1.0)
        d = rng.uniform(0.1, 1.5)
        n_counted, flops = counted_algorithm(pts, g, d)
        assert adaptive_length(pts, g, d) == reference(pts, g, d)[0] == n_counted, trial
        counts.append(flops)
    n_line, worst = counted_algorithm(line(), OPEN, 0.5)
    assert n_line == 9 and max(counts) <= worst
    print(f"executed FLOPs: worst case {worst} (straight line), random trials "
          f"{min(counts)}..{max(counts)}; documented worst case flop_count(9) = {flop_count(9)}")
    assert worst < 500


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
