"""amaranth.sim: the whole dataflow top == the fixed model in every build configuration
(all four of pipelined / not x with / without data reuse), and the pipelined build with reuse
is the fastest."""
import numpy as np
import pytest
from amaranth.sim import Simulator

from golden.fixed.dataflow.top import fixed_constants, quantize_states, run_dataflow
from golden.robot import load_robot
from hw.dataflow.top import Dataflow

SEED = 4406


def run_top(K, qf, dqf, **options):
    dut = Dataflow(K, **options)
    got = []

    async def src(ctx):
        for b in range(len(qf)):
            for i in range(K.n):
                ctx.set(dut.states.payload.q[i], int(qf[b, i]))
                ctx.set(dut.states.payload.dq[i], int(dqf[b, i]))
            ctx.set(dut.states.valid, 1)
            await ctx.tick().until(dut.states.ready)
            ctx.set(dut.states.valid, 0)
            while len(got) <= b:                 # one state at a time: cycles = latency
                await ctx.tick()

    async def sink(ctx):
        ctx.set(dut.result.ready, 1)
        while len(got) < len(qf):
            p, _ = await ctx.tick().sample(dut.result.payload, dut.result.valid).until(
                dut.result.valid)
            got.append({"p": list(p.p), "R": list(p.R), "dx": list(p.dx), "dJdq": list(p.dJdq),
                        "h": list(p.h), "flags": p.flags, "cycles": p.cycles})

    sim = Simulator(dut)
    sim.add_clock(1e-8)
    sim.add_testbench(src)
    sim.add_testbench(sink)
    sim.run_until(1e-8 * 3500 * len(qf))
    return got


@pytest.fixture(scope="module")
def panda():
    robot = load_robot("panda")
    rng = np.random.default_rng(SEED)
    print(f"seed {SEED}")
    q, dq = robot.random_states(2, rng)     # two steps: the second starts from the first's state
    qf, dqf, _ = quantize_states(q, dq)
    K = fixed_constants(robot)
    return K, qf, dqf, run_dataflow(K, qf, dqf)


CONFIGS = {"pipelined+reuse": dict(), "no-pipelining": dict(pipelined=False),
           "no-reuse,no-pipelining": dict(pipelined=False, reuse=False),
           "no-reuse,pipelined": dict(reuse=False)}


def assert_equals_model(got, model):
    assert len(got) == len(model["h"])
    for b, r in enumerate(got):
        assert r["p"] == list(model["p"][b]) and r["R"] == list(model["R"][b].ravel())
        assert r["dx"] == list(model["dx"][b]) and r["dJdq"] == list(model["dJdq"][b])
        assert r["h"] == list(model["h"][b]) and r["flags"] == model["flags"][b]


@pytest.fixture(scope="module")
def top_runs(panda):
    """run_top of each build configuration on the Panda states, simulated once per module."""
    K, qf, dqf, _ = panda
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = run_top(K, qf, dqf, **CONFIGS[name])
        return cache[name]
    return get


@pytest.mark.parametrize("name", list(CONFIGS))
def test_every_build_configuration_is_bit_exact(panda, top_runs, name):
    got = top_runs(name)
    assert_equals_model(got, panda[3])
    print(f"{name}: latency {got[0]['cycles']} cycles")


def test_pipelining_and_reuse_each_cut_latency_and_panda_meets_200_cycles(top_runs):
    """The ablation's order, and the issue's target: Panda pass <= 200 cycles (60 DSP48E1 is
    checked by `make synth`). run_top sends a state only after the previous result, so the
    first state's cycles are the latency of one state alone."""
    latency = {name: top_runs(name)[0]["cycles"] for name in CONFIGS}
    print(latency)
    assert (latency["pipelined+reuse"] < latency["no-pipelining"]
            < latency["no-reuse,no-pipelining"])
    assert latency["pipelined+reuse"] < latency["no-reuse,pipelined"] \
        < latency["no-reuse,no-pipelining"]
    assert latency["pipelined+reuse"] <= 200


def test_general_arm_computes_and_sends_the_relative_rotation_bit_exact(tmp_path):
    """A robot that is not axis-aligned (sim.vectors.general_arm_urdf) takes the general path:
    R_rel computed by the pose unit and sent as nine words; the top still equals the model."""
    from golden.fixed.dataflow import pose
    from sim.vectors import general_arm_urdf
    robot = load_robot(general_arm_urdf(tmp_path), ee_frame="panda_hand_tcp")
    assert pose.rotation_aliases(robot) is None
    rng = np.random.default_rng(SEED + 1)
    print(f"seed {SEED + 1}")
    q, dq = robot.random_states(2, rng)
    qf, dqf, _ = quantize_states(q, dq)
    K = fixed_constants(robot)
    model = run_dataflow(K, qf, dqf)
    got = run_top(K, qf, dqf)
    assert len(got) == len(qf)
    assert_equals_model(got, model)


@pytest.mark.parametrize("name", ["ur5", "ur10"])
def test_ur_arms_build_with_their_chosen_lanes_bit_exact(name):
    """Dataflow(K) with lanes=None builds with hw.datapath.lanes.choose_lanes(robot), which for the UR
    arms differs from the registry's Panda reference: the top still equals the model and its
    latency is the one the chooser's pipeline model predicted."""
    from hw.datapath.lanes import REFERENCE_LANES, choose_lanes, predict
    robot = load_robot(name)
    assert choose_lanes(robot) != REFERENCE_LANES
    rng = np.random.default_rng(SEED + 2)
    print(f"seed {SEED + 2}")
    q, dq = robot.random_states(2, rng)
    qf, dqf, _ = quantize_states(q, dq)
    K = fixed_constants(robot)
    got = run_top(K, qf, dqf)
    assert_equals_model(got, run_dataflow(K, qf, dqf))
    assert got[0]["cycles"] == predict(robot)["latency"] < predict(robot, REFERENCE_LANES)["latency"]
    print(f"{name}: latency {got[0]['cycles']} cycles with {choose_lanes(robot)}")
