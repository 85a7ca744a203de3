"""The frame-pipeline model (sim/speedup.py): its per-frame latency is the documented sum, the
communication the robot's motion hides is hidden, and more frames per inference never cost
more per frame."""
import pytest

from golden import paper
from sim.speedup import frame_ms


def test_corki_1_pays_inference_control_and_the_unhidden_communication():
    step = 4e-6
    want = paper.LLM_MS + 1e3 * (1000 / paper.FRAME_RATE) * step + (
        paper.COMM_MS - 1e3 / paper.FRAME_RATE)
    assert frame_ms(1, step, 1000.0) == pytest.approx(want)


def test_longer_trajectories_hide_communication_and_cost_less_per_frame():
    per_frame = [frame_ms(T, 4e-6, 1000.0) for T in range(1, 10)]
    assert all(a > b for a, b in zip(per_frame, per_frame[1:]))
    # from 2 frames on the motion (66.7 ms) hides the 43.4 ms of communication entirely
    assert frame_ms(2, 0.0, 1000.0) == pytest.approx(paper.LLM_MS / 2)


def test_energy_per_frame_falls_with_frames_per_inference():
    from sim.speedup import POWER_W, baseline_energy_j, frame_energy_j
    e = [frame_energy_j(T, 4e-6, 1000.0, POWER_W["fpga"]) for T in range(1, 10)]
    assert all(a > b for a, b in zip(e, e[1:])) and e[0] < baseline_energy_j()


# Frame by frame (the paper's per-frame latency and long-tail figures, Sec. 6.3)
import numpy as np  # noqa: E402

from sim.speedup import (EPISODE_FRAMES, episode, frame_latencies_ms,  # noqa: E402
                         inference_frames, relative_variation)

ACC = "accelerator, 417 cycles at 100 MHz (assumed clock)"


def _series(samples=None):
    samples = np.linspace(3.0e-6, 4.0e-6, 997) if samples is None else samples
    return episode({ACC: 4.17e-6, "CPU here: C++ Pinocchio, -O3": float(np.median(samples))},
                   samples, 1000.0)


@pytest.mark.parametrize("T", range(1, 10))
def test_corki_t_runs_inference_on_exactly_every_t_th_frame(T):
    infer = inference_frames(T, 45)
    assert np.flatnonzero(infer).tolist() == list(range(0, 45, T))
    lat, flags = frame_latencies_ms(T, 45, 1000.0, step_s=4e-6)
    assert (flags == infer).all()
    # only inference frames pay the inference
    assert lat[infer].min() > paper.LLM_MS and lat[~infer].max(initial=0.0) < 1.0


@pytest.mark.parametrize("T", range(1, 10))
def test_per_frame_latencies_average_to_the_tables_per_frame_figure(T):
    n = 9 * 5 * 7 * 8    # a whole number of T-frame trajectories for every T
    lat, _ = frame_latencies_ms(T, n, 1000.0, step_s=4.17e-6)
    assert lat.mean() == pytest.approx(frame_ms(T, 4.17e-6, 1000.0), rel=1e-12)


def test_measured_step_times_feed_each_frame_in_order_and_average_to_their_mean():
    samples = np.arange(1, 1501) * 1e-9          # 1500 steps = 45 frames at 1000 Hz
    lat, infer = frame_latencies_ms(5, 45, 1000.0, samples_s=samples)
    control = lat - infer * (paper.LLM_MS + max(0.0, paper.COMM_MS - 1e3 * 5 / 30))
    # frame i takes steps round(33.33 i) .. round(33.33 (i + 1)) - 1: 33, 34 or 33 steps
    assert control[0] == pytest.approx(1e3 * samples[:33].sum())
    assert control[1] == pytest.approx(1e3 * samples[33:67].sum())
    assert control.sum() == pytest.approx(1e3 * samples.sum())
    assert lat.mean() == pytest.approx(frame_ms(5, samples.mean(), 1000.0))


def test_the_baseline_is_flat_at_the_papers_frame_and_has_no_variation():
    lat, infer = _series()["baseline"]
    assert np.allclose(lat, paper.FRAME_MS) and infer.all()
    assert relative_variation(lat) == pytest.approx(0.0, abs=1e-12)


def test_sorted_series_is_the_same_multiset_and_longer_trajectories_have_longer_tails():
    series = _series()
    for lat, _ in series.values():
        srt = np.sort(lat)[::-1]
        assert np.array_equal(np.sort(srt), np.sort(lat)) and len(lat) == EPISODE_FRAMES
    cv = [relative_variation(series[f"Corki-{T}"][0]) for T in (1, 5, 9)]
    assert cv[0] < cv[1] < cv[2]


def test_the_figures_are_written(tmp_path):
    from sim.speedup import plot_frames, plot_long_tail
    series = _series()
    for path in (plot_frames(series, tmp_path / "f.png", 1000.0),
                 plot_long_tail(series, tmp_path / "t.png")):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000
