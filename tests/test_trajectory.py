"""golden.trajectory: set-points are consistent derivatives of one another, the layout round-trips,
fits recover segments, and malformed segments are refused."""
import numpy as np
import pytest

from golden.trajectory import (WIDTH, Segment, fit_segment, load_segments, rotation_log,
                               save_segments)
from golden.tsctc import axis_rotation

SEED = 7


def random_segment(rng, anchored=False):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    u = rng.normal(size=3)
    pos = rng.normal(scale=0.05, size=(3, 4))
    angle = rng.normal(scale=0.3, size=4)
    if anchored:                      # starts at the start pose, as policy segments do
        pos[:, 0] = 0.0
        angle[0] = 0.0
    return Segment(t0=rng.uniform(0, 5), duration=rng.uniform(0.05, 0.5),
                   p0=rng.uniform(-0.5, 0.5, size=3),
                   R0=axis_rotation(u / np.linalg.norm(u), np.array([rng.uniform(0, 3)]))[0],
                   pos=pos, axis=axis, angle=angle)


@pytest.fixture
def rng():
    print(f"seed={SEED}")
    return np.random.default_rng(SEED)


def test_velocity_and_acceleration_are_finite_differences_of_the_pose(rng):
    for _ in range(20):
        seg = random_segment(rng)
        t = seg.t0 + seg.duration * rng.uniform(0.05, 0.95, size=8)
        step = 1e-6
        here, ahead, back = seg.evaluate(t), seg.evaluate(t + step), seg.evaluate(t - step)
        np.testing.assert_allclose((ahead.p - back.p) / (2 * step), here.dx[:, :3], atol=1e-7)
        w_fd = rotation_log(ahead.R @ back.R.transpose(0, 2, 1)) / (2 * step)
        np.testing.assert_allclose(w_fd, here.dx[:, 3:], atol=1e-7)       # the true angular rate
        np.testing.assert_allclose((ahead.dx - back.dx) / (2 * step), here.ddx,
                                   atol=1e-6 * max(1, np.abs(here.ddx).max()))


def test_segment_starts_at_its_coefficients_and_holds_after_the_end(rng):
    seg = random_segment(rng)
    start = seg.evaluate(seg.t0)
    np.testing.assert_allclose(start.p[0], seg.p0 + seg.pos[:, 0])
    end, late = seg.evaluate(seg.t_end), seg.evaluate(seg.t_end + 1.0)
    assert not end.expired[0] and late.expired[0]
    np.testing.assert_allclose(late.p, end.p)
    np.testing.assert_allclose(late.R, end.R)
    assert np.all(late.dx == 0) and np.all(late.ddx == 0)


def test_time_before_the_start_is_refused(rng):
    seg = random_segment(rng)
    with pytest.raises(ValueError, match="before the segment start"):
        seg.evaluate(seg.t0 - 0.01)


def test_flat_layout_and_file_round_trip(rng, tmp_path):
    segs = [random_segment(rng) for _ in range(5)]
    for seg in segs:
        flat = seg.to_array()
        assert flat.shape == (WIDTH,)
        np.testing.assert_array_equal(Segment.from_array(flat).to_array(), flat)
    save_segments(tmp_path / "segs.npz", segs)
    back = load_segments(tmp_path / "segs.npz")
    for a, b in zip(segs, back):
        np.testing.assert_array_equal(a.to_array(), b.to_array())


def test_fit_recovers_a_single_axis_segment_from_its_waypoints(rng):
    for _ in range(10):
        seg = random_segment(rng, anchored=True)
        times = seg.duration * np.arange(1, 10) / 9
        way = seg.evaluate(seg.t0 + times)
        fit = fit_segment(seg.t0, seg.duration, seg.p0, seg.R0, times, way.p, way.R)
        t = seg.t0 + seg.duration * np.linspace(0, 1, 25)
        a, b = seg.evaluate(t), fit.evaluate(t)
        for name in ("p", "R", "dx", "ddx"):
            np.testing.assert_allclose(getattr(b, name), getattr(a, name), atol=1e-9)


@pytest.mark.parametrize("field,value,match", [
    ("duration", 0.0, "duration"), ("axis", np.array([1.0, 1.0, 0.0]), "unit"),
    ("pos", np.full((3, 4), np.nan), "not finite"), ("R0", np.diag([1.0, 1.0, -1.0]), "rotation"),
    ("angle", np.zeros(3), "shape")])
def test_malformed_segments_are_refused(rng, field, value, match):
    fields = {k: v for k, v in vars(random_segment(rng)).items()}
    fields[field] = value
    with pytest.raises(ValueError, match=match):
        Segment(**fields)
