"""Rollout trajectory segments in the golden.trajectory format (policy/export.py)."""
import numpy as np
import pytest
import torch

from golden.trajectory import load_segments, save_segments
from policy.evaluate import rollout
from policy.export import segments_of

SEED = 11


@pytest.fixture(scope="module")
def scene(tiny_policy):
    ds, model = tiny_policy(SEED)
    with torch.no_grad():     # turn about world z only, as the demonstrations (and so the
        model.pose_heads.weights[-1][3:5] = 0.0    # trained policies) do: a fixed-axis segment
        model.pose_heads.biases[-1][3:5] = 0.0     # then represents the rotation exactly
    idx = np.array([1])                                    # a pick_place scene
    r = rollout(model, [ds.tasks(idx)], ds.init_p[idx], ds.init_R[idx], seed=SEED, max_steps=40,
                record_segments=True)
    return r


def test_segments_cover_the_rollout_in_physical_units(scene):
    segs, pos_err, rot_err = segments_of(scene.segments[0])
    assert len(segs) == 8                                  # 40 steps, 5 per inference
    assert np.isclose(segs[0].t0, 0.0) and np.isclose(segs[-1].t_end, 40 / 30.0)
    for a, b in zip(segs[:-1], segs[1:]):
        assert np.isclose(a.t_end, b.t0)
    # the segments pass through the executed poses: a Corki trajectory is a cubic, so the fit
    # error is what re-anchoring at the start pose and action clipping cost, well under 1 mm
    assert pos_err < 1e-3 and rot_err < 1e-3
    # and each segment ends where the next one starts (the tool's pose at the next inference)
    for a, (t_step, p0, R0, _, _) in zip(segs[:-1], scene.segments[0][1:]):
        end = a.evaluate(a.t_end)
        assert np.linalg.norm(end.p[0] - p0) < 1e-3


def test_save_load_round_trip_is_exact(scene, tmp_path):
    segs, _, _ = segments_of(scene.segments[0])
    save_segments(tmp_path / "segs.npz", segs)
    back = load_segments(tmp_path / "segs.npz")
    assert len(back) == len(segs)
    for a, b in zip(segs, back):
        assert np.array_equal(a.to_array(), b.to_array())
        t = a.t0 + np.linspace(0, a.duration, 7)
        sa, sb = a.evaluate(t), b.evaluate(t)
        assert np.array_equal(sa.p, sb.p) and np.array_equal(sa.R, sb.R)
