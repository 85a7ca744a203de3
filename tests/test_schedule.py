"""The scheduler's rules in plain Python (hw/datapath/schedule.py), no simulator.

A symbolic replay of the microcode (`replay`) follows the register file cycle by cycle with the
engine's timing (operands fetched in slot + 1, MAC results written in f + READ_SLOTS + 1,
reciprocal results in f + RECIP_READ_SLOTS + 1, same-cycle bypass) and checks that every
operand read sees the value the statement names: hazards, bank use, lane fit and register
sharing are all caught by it.
"""
import dataclasses

import numpy as np
import pytest

from golden.fixed.taskspace import control_step as ts
from golden.fixed.dataflow.top import fixed_constants
from golden.fixed.datapath.formats import ROT, TORQUE
from golden.fixed.datapath.program import UnitBuilder, UnitSpec
from golden.robot import load_robot
from hw import registry
from hw.datapath.schedule import (B_IMM, B_REG, READ_SLOTS, RECIP_READ_SLOTS, schedule)
from hw.taskspace.control_step import READ_PORTS
from tests.test_regfile import taskspace_ram_schedule


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def check_reads(stmts, slots, initial, n_mac):
    """Replay one program's microcode with value names -> problems (empty: every read is right).

    stmts: the program's statements; slots: its microcode per lane; initial: {register index:
    value name} at the start (inputs, carried state in the other bank); n_mac: MAC lanes (the
    rest are reciprocal lanes). A run (a statement's consecutive terms on one lane) writes its
    destination in cycle last slot + READ_SLOTS + 1 (reciprocal lanes RECIP_READ_SLOTS + 1);
    an operand fetched in cycle slot + 1 sees the writes of that cycle (bypass). Each run must
    read exactly the operands of one statement, which then names its result."""
    runs = []
    for lane, lane_slots in enumerate(slots):
        cur = []
        for t, ins in enumerate(lane_slots):
            if ins is None:
                continue
            cur.append((t, ins))
            if ins.last:
                runs.append((lane, cur))
                cur = []
    if len(runs) != len(stmts):
        return [f"{len(runs)} runs for {len(stmts)} statements"]
    writes, reads = {}, {}
    for lane, run in runs:
        lat = RECIP_READ_SLOTS if lane >= n_mac else READ_SLOTS
        writes.setdefault(run[-1][0] + lat + 1, []).append((lane, run))
        for t, _ in run:
            reads.setdefault(t + 1, []).append((lane, t))
    value = {r: frozenset([x]) for r, x in initial.items()}   # register -> names it holds
    seen = {}                                   # (lane, slot) -> register file at its fetch
    problems = []
    for c in range(max(list(writes) + list(reads)) + 1):
        for lane, run in writes.get(c, []):
            got = [_operands(seen[(lane, t)], ins, lane, n_mac) for t, ins in run]
            shift = run[-1][1].shift
            ok = [st for st in stmts if len(st.terms) == len(run)
                  and (st.op == "recip" or st.shift == shift) and _same_operands(st, got)]
            if not ok:
                problems.append(f"cycle {c}: lane {lane} wrote r{run[-1][1].dst} from "
                                f"{got[:3]}: no statement reads that")
                continue
            # statements with the same operands, products and rounding (e.g. a copy of a
            # rotation entry as R_ee and as a row of Y) are the same value: the register
            # holds all of their names
            # (they differ only in their saturation width, which no such copy reaches)
            value[run[-1][1].dst] = frozenset(st.dst for st in ok)
        for lane, t in reads.get(c, []):
            seen[(lane, t)] = dict(value)
    return problems


def _operands(regs, ins, lane, n_mac):
    """(names a may be, names b may be, immediate, neg, shl) of one microcode word: two
    statements with the same operand names (t = md + sigma, q = md + 2 sigma) differ in
    their immediates."""
    a = frozenset([None]) if ins.a_imm else regs.get(ins.a, frozenset([f"?r{ins.a}"]))
    b = (regs.get(ins.b, frozenset([f"?r{ins.b}"])) if (lane < n_mac and ins.b_mode == B_REG)
         else frozenset([None]))
    imm = ins.imm if (ins.a_imm or ins.b_mode == B_IMM) else None
    return a, b, imm, ins.neg, ins.shl


def _same_operands(stmt, reads):
    """Each term of stmt matched to its own read (greedy: names are rarely ambiguous)."""
    left = list(reads)
    for t in stmt.terms:
        a = t.a if t.kind != "c" else None
        b = t.b if t.kind in ("vv", "vr") else None
        imm = t.imm if t.kind in ("vc", "c") or (t.kind == "vr" and t.a is None) else None
        # a register x register product may read its operands either way round
        # (hw.datapath.schedule puts an input on a)
        hit = next((r for r in left if ((a in r[0] and b in r[1])
                                        or (t.kind == "vv" and a in r[1] and b in r[0]))
                    and r[2] == imm and r[3] == int(t.neg) and r[4] == t.shl), None)
        if hit is None:
            return False
        left.remove(hit)
    return True


def test_taskspace_schedule_reads_every_operand_at_the_right_value(panda):
    spec = ts.unit_spec(ts.build_program(panda))
    for lanes, alloc in (((6, 2), False), ((6, 2), True), ((3, 1), True)):
        sch = schedule(spec, sum(lanes), full=lanes[0], allocate=alloc)
        assert _check(spec, sch, lanes) == [], (lanes, alloc)


def _check(spec, sch, lanes, program=0):
    """check_reads on a one-program unit without carried state."""
    index = {n: k for k, n in enumerate(sch.registers)}
    return check_reads(spec.programs[program].stmts, sch.slots[program],
                       {index[x]: x for x in spec.inputs}, lanes[0] + lanes[1])


def test_allocation_shares_registers_and_keeps_the_length(panda):
    spec = ts.unit_spec(ts.build_program(panda))
    plain = schedule(spec, 8, full=6)
    shared = schedule(spec, 8, full=6, allocate=True)
    assert shared.lengths == plain.lengths
    pinned = len(spec.inputs) + len(spec.outputs)
    assert pinned < len(shared.registers) < len(plain.registers)
    # the intermediates that stay inside one program share registers: far fewer temporaries
    # than such values (the rest are read by another program: the gate's reuse needs them)
    temps = [r for r in shared.registers if r.startswith("t") and r[1:].isdigit()]
    made = [{st.dst for st in p.stmts} for p in spec.programs]
    used = [{x for st in p.stmts for t in st.terms for x in (t.a, t.b) if x} for p in
            spec.programs]
    crossing = {x for mj, uj in zip(made, used) for x in uj - mj}
    local = set().union(*made) - crossing - set(spec.outputs)
    assert len(temps) < len(local) // 3, (len(temps), len(local))
    # inputs and outputs keep their own registers, at the same names
    for x in list(spec.inputs) + list(spec.outputs):
        assert x in shared.registers


def test_register_products_only_on_full_lanes_and_reciprocals_on_their_lane(panda):
    spec = ts.unit_spec(ts.build_program(panda))
    full, const = 5, 3
    sch = schedule(spec, full + const, full=full)
    n_mac = full + const
    assert len(sch.slots[0]) == n_mac + len(sch.recip_formats) == n_mac + 1   # one, shared
    for lane, slots in enumerate(sch.slots[0]):
        for ins in filter(None, slots):
            if full <= lane < n_mac:
                assert ins.b_mode != B_REG and not ins.recip, "register product on a const lane"


def test_a_product_of_an_input_and_a_result_reads_the_input_on_a(panda):
    """The b ports of the lanes then read few inputs (their multiplexers over the input
    flip-flops shrink, hw/datapath/regfile.py); the products that read two inputs are the
    only ones left reading an input on b."""
    sch, mac_lanes = taskspace_ram_schedule(panda, READ_PORTS)
    counts = {"input on a": 0, "input on b": 0}
    for prog in sch.slots:
        for slots in prog[:mac_lanes]:
            for ins in filter(None, slots):
                if ins.a_imm or ins.b_mode != B_REG or ins.recip:
                    continue
                a_in, b_in = ins.a not in sch.writers, ins.b not in sch.writers
                if a_in != b_in:
                    counts["input on a" if a_in else "input on b"] += 1
    assert counts["input on a"] > 100 and counts["input on b"] == 0, counts


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_lane_affinity_reads_fewer_inputs_per_operand_port_and_lengthens_no_program(name):
    """The task-space unit's schedule (TaskSpaceUnit's options) with and without lane
    affinity: no program gets longer, and its operand ports read fewer input flip-flops in
    all (hw.datapath.regfile.RegisterPlan.ff_read)."""
    from hw.datapath.regfile import RegisterPlan
    inputs, lengths = {}, {}
    for affinity in (False, True):
        sch, mac_lanes = taskspace_ram_schedule(load_robot(name), READ_PORTS, affinity)
        plan = RegisterPlan.of(sch, mac_lanes, static_bypass=True, read_ports=3)
        inputs[affinity] = sum(len(r) for r in plan.ff_read.values())
        lengths[affinity] = sch.lengths
    print(f"{name}: input reads per port {inputs}, lengths {lengths}")
    assert all(a <= b for a, b in zip(lengths[True], lengths[False]))
    assert inputs[True] < 0.95 * inputs[False]


def test_reciprocal_result_is_not_read_before_its_latency():
    b = UnitBuilder({"x": ts.A_TS, "a": ts.A_TS})
    b.recip("r", "x")
    b.stmt("y", ts.L_A, [("a", "r")])
    spec = UnitSpec(name="t", inputs={"x": ts.A_TS, "a": ts.A_TS}, outputs={"y": ts.L_A},
                    carry={}, carry_fmt={}, programs=[b.program(["y"])], link_order=[0])
    sch = schedule(spec, 1)
    recip_slot = next(t for t, i in enumerate(sch.slots[0][1]) if i is not None)
    use_slot = next(t for t, i in enumerate(sch.slots[0][0]) if i is not None)
    assert use_slot - recip_slot == RECIP_READ_SLOTS
    assert _check(spec, sch, (1, 0)) == []


def test_dataflow_links_read_the_previous_links_bank(panda):
    # carried state has no registers of its own: link k reads link k-1's results from the
    # other bank (x@(k-1)%2) and writes its own bank; replay links 1 and 2 of two units
    consts = fixed_constants(panda)
    for name in ("pose", "velocity"):
        unit = consts.units[name]
        sch = schedule(unit, 2)
        index = {n: k for k, n in enumerate(sch.registers)}
        for k in (1, 2):
            initial = {index[x]: x for x in unit.inputs}
            initial.update({index[f"{src}@{(k - 1) % 2}"]: sym
                            for sym, src in unit.carry.items()})
            assert check_reads(unit.programs[k].stmts, sch.slots[k], initial, 2) == [], \
                (name, k)


def test_a_wrong_bank_is_caught(panda):
    # the replay is not vacuous: point link 1's carried reads at its own bank and it fails
    unit = fixed_constants(panda).units["pose"]
    sch = schedule(unit, 2)
    index = {n: k for k, n in enumerate(sch.registers)}
    initial = {index[x]: x for x in unit.inputs}
    initial.update({index[f"{src}@1"]: sym for sym, src in unit.carry.items()})
    assert check_reads(unit.programs[1].stmts, sch.slots[1], initial, 2) != []


def test_refuses_shifts_outside_the_instruction_fields():
    b = UnitBuilder({"x": ROT})
    b.stmt("y", TORQUE, [("x", "x")])
    prog = b.program(["y"])
    s = prog.stmts[0]
    prog.stmts[0] = dataclasses.replace(s, shift=200)
    spec = UnitSpec(name="t", inputs={"x": ROT}, outputs={"y": TORQUE}, carry={},
                    carry_fmt={}, programs=[prog], link_order=[0])
    with pytest.raises(ValueError, match="shift 200 out of range"):
        schedule(spec, 1)


def random_spec(rng, statements):
    """A one-program unit of `statements` random sums of 1-3 register products over 4 inputs
    and the earlier results; its last 3 results are the outputs."""
    inputs = {f"i{k}": ROT for k in range(4)}
    b = UnitBuilder(inputs)
    names = list(inputs)
    for k in range(statements):
        picks = rng.choice(names, size=(int(rng.integers(1, 4)), 2))
        b.stmt(f"s{k}", ROT, [(str(x), str(y)) for x, y in picks])
        names.append(f"s{k}")
    outs = names[-3:]
    return UnitSpec(name="r", inputs=inputs, outputs={x: ROT for x in outs}, carry={},
                    carry_fmt={}, programs=[b.program(outs)], link_order=[0])


def test_seeded_random_programs_replay():
    rng = np.random.default_rng(77)
    print("seed 77")
    for trial in range(5):
        spec = random_spec(rng, 30)
        for lanes, alloc in (((1, 0), True), ((3, 0), True), ((2, 0), False)):
            sch = schedule(spec, sum(lanes), full=lanes[0], allocate=alloc)
            assert _check(spec, sch, lanes) == [], (trial, lanes, alloc)


def test_no_schedule_beats_the_critical_path_and_unlimited_lanes_reach_it(panda):
    from hw.datapath.schedule import critical_path
    tsp = ts.build_program(panda)
    spec = ts.unit_spec(tsp)
    sch = schedule(spec, 8, full=6)
    wide = schedule(spec, 64, full=64)
    for prog, length, unlimited in zip(spec.programs, sch.lengths, wide.lengths):
        cp = critical_path(prog)
        assert cp <= unlimited <= length
        assert unlimited <= cp + 12          # the list scheduler gets close with ample lanes


def test_taskspace_report_prints_each_program(panda, capsys):
    from sim.step import report_programs
    assert report_programs(panda) == 0
    out = capsys.readouterr().out
    assert "poses, every group (FULL)" in out and "segment Lambda" in out and "tail, law joint-bias" in out
    assert "registers after allocation" in out and "DSP48E1 by lane count" in out


def test_a_gated_steps_tail_splits_at_h_and_leaves_less_after_it(panda):
    """The split tail: its part before h (TAIL_EE) reads no h, every statement of the part
    after it (TAIL_H) depends on h, and the part after h is scheduled in fewer slots than the
    whole tail a FULL step runs (what the gated step's latency is made of)."""
    tsp = ts.build_program(panda)
    lanes = registry.UNITS["taskspace"].lanes
    sch = schedule(ts.unit_spec(tsp), sum(lanes), full=lanes[0])
    h = {f"h_{i}" for i in range(panda.n)}
    for k, law in enumerate(ts.LAWS):
        before, after = tsp.programs[ts.TAIL_EE + k], tsp.programs[ts.TAIL_H + k]
        reads = lambda st: {x for t in st.terms for x in (t.a, t.b) if x is not None}
        assert not any(reads(st) & h for st in before.stmts), law
        reached = set(h)
        for st in after.stmts:
            assert reads(st) & reached, (law, st.dst)
            reached.add(st.dst)
        assert sch.lengths[ts.TAIL_H + k] < sch.lengths[ts.TAIL + k], law


def test_read_ports_bound_the_registers_read_from_each_bank_per_slot_and_still_replay():
    """read_ports=k (the J^T-copy ablation): in every slot at most k distinct registers are
    read from one lane's bank and the microcode still reads every operand at the right value;
    read_ports=1 with a product of two registers of one bank is refused."""
    from hw.datapath.regfile import RegisterPlan, _reads
    rng = np.random.default_rng(78)
    print("seed 78")
    spec = random_spec(rng, 60)
    lengths = {}
    for ports in (None, 3, 2):
        sch = schedule(spec, 4, full=4, allocate=True, single_writer=True, read_ports=ports)
        assert _check(spec, sch, (4, 0)) == [], ports
        plan = RegisterPlan.of(sch, 4)
        for slot in range(sch.lengths[0]):
            per_bank = {}
            for lane, lane_slots in enumerate(sch.slots[0]):
                if lane_slots[slot] is not None:
                    for _, reg in _reads(lane_slots[slot], lane, 4):
                        if reg in plan.writer_of:
                            per_bank.setdefault(plan.writer_of[reg], set()).add(reg)
            if ports is not None:
                assert all(len(v) <= ports for v in per_bank.values()), (ports, slot)
        lengths[ports] = sch.lengths[0]
    print("slots by read ports:", lengths)     # (a list schedule: not always monotone)
    with pytest.raises(ValueError, match="cannot fetch both"):
        schedule(spec, 4, full=4, allocate=True, single_writer=True, read_ports=1)
