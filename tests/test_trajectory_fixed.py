"""Fixed-point trajectory model (golden.fixed.taskspace.trajectory) against the float golden
(golden.trajectory.Segment.evaluate) on seeded random segments: SI error bounds (measured,
with headroom), the hold after the end and before the start, refusal of bad segments."""
import numpy as np
import pytest

from golden.fixed.taskspace import trajectory as tr
from golden.fixed.datapath.formats import TRAJ_MIN_DURATION
from golden.trajectory import Segment
from golden.tsctc import axis_rotation

SEED = 5150
# Max abs error, SI, over the seeded segments below (measured: see test docstring).
BOUND = {"p": 2e-8, "R": 3e-8, "v": 3e-7, "w": 3e-7, "dv": 1e-5, "dw": 1e-5}


def random_segment(rng, duration=None):
    """A policy-like random segment: T in [0.05, 0.5] s, speeds up to ~1 m/s, ~2 rad/s."""
    T = rng.uniform(0.05, 0.5) if duration is None else duration
    axis = rng.normal(size=3)
    u = rng.normal(size=3)
    return Segment(t0=rng.uniform(0, 100), duration=T, p0=rng.uniform(-0.8, 0.8, size=3),
                   R0=axis_rotation(u / np.linalg.norm(u), np.array([rng.uniform(0, 3)]))[0],
                   pos=rng.normal(scale=0.3 * T, size=(3, 4)), axis=axis / np.linalg.norm(axis),
                   angle=rng.normal(scale=0.6 * T, size=4) + [rng.uniform(-2, 2), 0, 0, 0])


def errors(seg, ticks):
    """{quantity: max abs error (SI)} of the fixed model against the float golden."""
    f = tr.evaluate_fixed(tr.pack_segment(seg), ticks)
    assert not f.saturated.any()
    g, s = seg.evaluate(ticks * tr.CONTROL_PERIOD), f.si()
    assert np.array_equal(s.expired, g.expired)
    d = {"p": s.p - g.p, "R": s.R - g.R, "v": s.dx[:, :3] - g.dx[:, :3],
         "w": s.dx[:, 3:] - g.dx[:, 3:], "dv": s.ddx[:, :3] - g.ddx[:, :3],
         "dw": s.ddx[:, 3:] - g.ddx[:, 3:]}
    return {k: float(np.abs(v).max()) for k, v in d.items()}


def segment_ticks(seg, extra=5):
    """Every tick from t0 to t0 + T plus a few after (not within 1 ns of the end)."""
    k = np.arange(int(np.ceil(seg.t0 / tr.CONTROL_PERIOD - 1e-9)),
                  int(seg.t_end / tr.CONTROL_PERIOD) + extra)
    return k[np.abs(k * tr.CONTROL_PERIOD - seg.t_end) > 1e-9]


def test_fixed_model_matches_the_float_segment_within_measured_bounds():
    """300 segments, every tick: measured (seed 5150) p 8.3e-9 m, R 1.6e-8, v 1.9e-7 m/s,
    w 1.1e-7 rad/s, dv 6.1e-6 m/s^2, dw 4.0e-6 rad/s^2 (the short segments: the coefficient
    words' lsb times (1 + 2 + 3) / T); BOUND has 1.6-2.7x headroom."""
    print(f"seed {SEED}")
    rng = np.random.default_rng(SEED)
    worst = dict.fromkeys(BOUND, 0.0)
    for _ in range(300):
        seg = random_segment(rng)
        for k, v in errors(seg, segment_ticks(seg)).items():
            worst[k] = max(worst[k], v)
    print("max abs errors:", {k: f"{v:.2e}" for k, v in worst.items()})
    assert all(worst[k] <= BOUND[k] for k in BOUND), worst


def test_after_the_end_the_final_pose_holds_with_zero_rates_and_expired():
    rng = np.random.default_rng(SEED + 1)
    seg = random_segment(rng)
    w = tr.pack_segment(seg)
    end = w["t0_tick"] + w["dur"] // tr.ELAPSED_ONE
    late = tr.evaluate_fixed(w, [end + 1, end + 2, end + 10 ** 6])
    assert late.expired.all() and not late.early.any()
    assert (late.dx_d == 0).all() and (late.ddx_d == 0).all()
    for x in (late.p_d, late.R_d):
        assert (x == x[0]).all()
    final = seg.evaluate(seg.t_end)
    assert np.abs(late.si().p[0] - final.p[0]).max() < BOUND["p"]
    assert np.abs(late.si().R[0] - final.R[0]).max() < BOUND["R"]


def test_before_the_start_the_start_pose_holds_with_zero_rates_and_early():
    rng = np.random.default_rng(SEED + 2)
    seg = random_segment(rng)
    w = tr.pack_segment(seg)
    early = tr.evaluate_fixed(w, [w["t0_tick"] - 5, w["t0_tick"]])
    start = tr.evaluate_fixed(w, [w["t0_tick"] - 100])
    assert early.early.all() and not early.expired.any()
    assert (early.dx_d == 0).all() and (early.ddx_d == 0).all()
    assert (early.p_d == start.p_d).all() and (early.R_d == start.R_d).all()
    assert np.abs(start.si().p[0] - seg.evaluate(seg.t0).p[0]).max() < BOUND["p"]


def _flat(seg, **change):
    a = seg.to_array()
    at = {"t0": 0, "duration": 1, "p0": 2, "pos": 14, "angle": 29}
    for k, v in change.items():
        a[at[k]] = v
    return a


@pytest.mark.parametrize("change, message", [
    ({"t0": np.nan}, "not finite"),
    ({"duration": 0.0}, "duration must be > 0"),
    ({"duration": -0.1}, "duration must be > 0"),
    ({"duration": TRAJ_MIN_DURATION / 2}, "below"),
    ({"duration": 3.0}, "more than traj_elapsed"),
    ({"p0": 9.0}, "does not fit pos"),
    ({"pos": 7.9}, "axis 0 value can reach"),
    ({"angle": 9.0}, "does not fit angle"),
    ({"t0": 3e6}, "outside traj_tick"),
])
def test_bad_segments_are_refused_at_packing(change, message):
    rng = np.random.default_rng(SEED + 3)
    with pytest.raises(ValueError, match=message):
        tr.pack_segment(_flat(random_segment(rng, duration=0.3), **change))


def test_a_too_fast_segment_is_refused_not_wrapped():
    rng = np.random.default_rng(SEED + 4)
    seg = random_segment(rng, duration=0.05)
    fast = _flat(seg, angle=0.0)
    fast[30] = 1.0                  # angle_1: 1 rad over 50 ms, 3 x that = 60 rad/s > 32
    fast[31] = 0.5
    with pytest.raises(ValueError, match="angle velocity can reach"):
        tr.pack_segment(fast)


def test_segment_words_follow_the_layout():
    names = list(tr.SEGMENT_WORDS)
    assert names[:7] == ["t0_tick", "t0_frac", "dur", "rate_hi", "rate_lo", "inv_t", "inv_t2"]
    assert names[7:10] == ["p0_0", "p0_1", "p0_2"] and names[-4:] == [f"angle_{k}"
                                                                     for k in range(4)]
    assert len(names) == 7 + 3 + 9 + 12 + 3 + 4


def test_numerics_section_lists_the_trajectory_formats_dsp_and_errors():
    from golden.fixed.datapath.formats import TRAJ_FORMATS
    from golden.numerics import trajectory_section
    text = trajectory_section(segments=5, seed=SEED)
    assert all(f"| {name} |" in text for name in TRAJ_FORMATS)
    assert "4 DSP48E1" in text and "| dw (rad/s^2) |" in text
