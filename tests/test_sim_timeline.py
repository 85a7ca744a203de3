"""sim/timeline.py: the per-unit timeline of one state (amaranth.sim) and the units' pacing
(hw.datapath.engine schedules), which docs/RESULTS.md quotes and make sim bounds the II with."""
import pytest

from golden.robot import load_robot
from sim.timeline import TRACED, pacer_ii, timeline, unit_pacing, unlimited_lanes


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def test_timeline_is_ordered_along_the_pipeline_and_ends_at_the_hw_latency(panda):
    t = timeline(panda)
    assert t["bit_exact"] and t["result"] == t["hw_cycles"]
    n = panda.n
    for name in TRACED[:-1]:
        assert sorted(t[name]) == list(range(n)), name
    assert list(t["end_effector"]) == [n - 1]
    order = ("sincos", "pose", "velocity", "acceleration", "force")
    for a, b in zip(order, order[1:]):                 # a link leaves a unit before the next
        assert all(t[a][k] < t[b][k] for k in range(n)), (a, b)
    assert max(t["torque"].values()) == t["torque"][0] == t["result"]   # h of link 0 is last


def test_pacer_is_the_unit_with_most_cycles_per_step(panda):
    pacing = unit_pacing(panda)
    name, ii = pacer_ii(panda)
    assert ii == max(total for _, total in pacing.values()) == pacing[name][1]
    assert all(len(cpl) == (1 if u == "end_effector" else panda.n)
               for u, (cpl, _) in pacing.items())


def test_unlimited_lanes_shorten_no_program_further_and_cut_latency(panda):
    from hw.datapath.schedule import schedule
    from sim.timeline import _unit
    full = unlimited_lanes(panda)
    for name, k in full.items():
        spec = _unit(panda, name, 1).spec
        assert schedule(spec, k + 4, overlap=True).lengths == schedule(spec, k, overlap=True).lengths
        if k > 1:
            assert schedule(spec, k - 1, overlap=True).lengths != schedule(spec, k, overlap=True).lengths
    wide = timeline(panda, {u: (k, 0) for u, k in full.items()})
    default = timeline(panda)
    print(f"latency default lanes {default['result']}, unlimited {wide['result']}")
    assert wide["bit_exact"] and wide["result"] < default["result"]
