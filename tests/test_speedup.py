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
