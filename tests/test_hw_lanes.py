"""hw/datapath/lanes.py: the per-robot lane chooser of the dataflow units (within the DSP budget,
deterministic, never worse than the registry's Panda reference) and its pipeline model, which
must give the RTL's own cycles (amaranth.sim, sim.timeline.burst)."""
import pytest

from golden.robot import load_robot
from hw.datapath import lanes as hl
from hw.datapath.lanes import BUDGET_DSP, REFERENCE_LANES, choose_lanes, lanes_dsp, predict


@pytest.fixture(scope="module")
def robots(tmp_path_factory):
    from sim.vectors import general_arm_urdf
    tilted = general_arm_urdf(tmp_path_factory.mktemp("tilted"))
    return {"panda": load_robot("panda"), "ur5": load_robot("ur5"), "ur10": load_robot("ur10"),
            "tilted": load_robot(tilted, ee_frame="panda_hand_tcp")}


def test_budget_is_the_reference_lanes_cost_by_dsp_cost():
    from golden.fixed.datapath.formats import IMM_BITS, WORD
    from golden.numerics import dsp_cost
    assert BUDGET_DSP == sum(f * dsp_cost(WORD, WORD) + c * dsp_cost(WORD, IMM_BITS)
                             for f, c in REFERENCE_LANES.values()) == 60


@pytest.mark.parametrize("name", ["panda", "ur5", "ur10", "tilted"])
def test_chosen_lanes_stay_within_the_budget_and_beat_or_equal_the_reference(robots, name):
    robot = robots[name]
    chosen = choose_lanes(robot)
    assert set(chosen) == set(REFERENCE_LANES)
    assert all(f >= 1 and c >= 0 for f, c in chosen.values())
    assert lanes_dsp(chosen) <= BUDGET_DSP
    got, ref = predict(robot), predict(robot, REFERENCE_LANES)
    print(f"{name}: chosen {chosen} {got['latency']} cycles, II {got['ii']}, {got['dsp']} DSP; "
          f"reference {ref['latency']}, {ref['ii']}")
    assert (got["latency"], got["ii"]) <= (ref["latency"], ref["ii"])


def test_a_smaller_budget_is_respected(robots):
    chosen = choose_lanes(robots["ur10"], budget_dsp=40)
    assert lanes_dsp(chosen) <= 40


def test_chooser_is_deterministic(robots, monkeypatch):
    robot = robots["ur10"]
    first = choose_lanes(robot)
    monkeypatch.setattr(hl, "_CHOSEN", {})          # recompute from scratch
    assert choose_lanes(robot) == first
    assert choose_lanes(robot) is not choose_lanes(robot)      # callers get copies


def test_chooser_is_never_worse_than_the_reference_on_the_panda_in_rtl(robots):
    from sim.timeline import burst
    panda = robots["panda"]
    chosen, ref = burst(panda), burst(panda, REFERENCE_LANES)
    assert chosen["bit_exact"] and ref["bit_exact"]
    assert (chosen["latency"], chosen["ii"]) <= (ref["latency"], ref["ii"]) <= (197, 84)


@pytest.mark.parametrize("name,lanes", [
    ("panda", None), ("ur10", None), ("tilted", None), ("ur5", REFERENCE_LANES),
    ("panda", {"pose": (1, 2), "velocity": (2, 1), "acceleration": (1, 0), "force": (2, 3),
               "torque": (1, 1), "end_effector": (2, 2)})])
def test_pipeline_model_gives_the_rtl_latency_and_ii(robots, name, lanes):
    """The chooser's model against amaranth.sim of the whole Dataflow on a burst of three
    states (the RTL's cycle counter and result intervals), which is also bit-exact."""
    from sim.timeline import burst
    robot = robots[name]
    model, rtl = predict(robot, lanes), burst(robot, lanes)
    print(f"{name} {model['lanes']}: model {model['latency']}/{model['ii']}, "
          f"rtl {rtl['latency']}/{rtl['ii']}")
    assert rtl["bit_exact"]
    assert (model["latency"], model["ii"]) == (rtl["latency"], rtl["ii"])


def test_dataflow_builds_with_the_chosen_lanes_and_explicit_lanes_override(robots):
    from golden.fixed.dataflow.top import fixed_constants
    from hw.dataflow.top import Dataflow
    robot = robots["ur10"]
    K = fixed_constants(robot)

    def lanes_of(**options):
        dut = Dataflow(K, **options)
        dut._MustUse__silence = True                # built for its lanes only
        return dut.lanes
    assert lanes_of() == choose_lanes(robot) != REFERENCE_LANES
    assert lanes_of(lanes={"force": (2, 1)}) == {**choose_lanes(robot), "force": (2, 1)}
    assert lanes_of(lanes=REFERENCE_LANES) == REFERENCE_LANES


@pytest.mark.parametrize("name", ["panda", "ur5", "tilted"])
def test_register_files_move_to_lut_ram_only_where_no_cycle_gets_later(robots, name):
    """choose_regfiles: some units go to LUT-RAM, and the model's latency, II and the cycles
    the last pose and the end-effector words leave are no later than with flip-flops only
    (test_pipeline_model_gives_the_rtl_latency_and_ii: the model is the RTL's)."""
    robot = robots[name]
    used = hl.dataflow_lanes(robot)
    files = hl.choose_regfiles(robot, used)
    units = hl._Units(robot)
    chosen, ff = hl._times(units, used, files), hl._times(units, used)
    print(f"{name}: {files}; latency, II, poses, ee {chosen} (flip-flops only {ff})")
    assert "ram" in files.values()
    assert all(a <= b for a, b in zip(chosen, ff))


@pytest.mark.parametrize("name", ["panda", "ur5", "tilted"])
def test_a_sincos_bank_replaces_the_pipelined_cordic_only_where_no_cycle_gets_later(robots, name):
    """choose_sincos_units: a bank of at most MAX_SINCOS_UNITS iterative CORDICs, and the
    model's latency, II, last pose and end-effector cycles no later than with the pipelined
    unit; a bank of one (one angle at a time) would make the Panda's pass later."""
    robot = robots[name]
    used = hl.dataflow_lanes(robot)
    files = hl.choose_regfiles(robot, used)
    count = hl.choose_sincos_units(robot, used, files)
    units = hl._Units(robot)
    print(f"{name}: {count} iterative CORDICs")
    assert count is not None and 1 <= count <= hl.MAX_SINCOS_UNITS
    assert all(a <= b for a, b in zip(hl._times(units, used, files, count),
                                      hl._times(units, used, files)))
    if name == "panda":
        assert hl._times(units, used, files, 1)[0] > hl._times(units, used, files)[0]


def test_pipeline_model_of_a_slow_sincos_bank_gives_the_rtl_latency_and_ii(robots):
    """The model's SinCosBank where it delays the pass (one unit, one angle every STAGES
    cycles) against amaranth.sim of the Dataflow built with it."""
    from sim.timeline import burst
    robot = robots["panda"]
    used = hl.dataflow_lanes(robot)
    files = hl.choose_regfiles(robot, used)
    model = hl._times(hl._Units(robot), used, files, 1)
    rtl = burst(robot, sincos_units=1)
    print(f"panda, one iterative CORDIC: model {model[:2]}, rtl {rtl['latency']}/{rtl['ii']}")
    assert rtl["bit_exact"]
    assert model[:2] == (rtl["latency"], rtl["ii"])
