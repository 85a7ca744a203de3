"""The RAM register file's plan (hw/datapath/regfile.py), in plain Python: one writer lane per
register, and microcode fields that address exactly the register each word reads."""
import pytest

from golden.fixed.taskspace import control_step as model
from golden.robot import load_robot
from hw import registry
from hw.datapath.regfile import FF, Bypass, RegisterPlan, _reads
from hw.datapath.schedule import schedule


def taskspace_ram_schedule(robot, read_ports=None, lane_affinity=True):
    """(schedule, MAC lanes) of the robot's task-space program with TaskSpaceUnit's options
    (hw.datapath.engine.schedule: remembered per process, shared with the RTL tests)."""
    from hw.datapath.engine import schedule as remembered
    spec = model.unit_spec(model.build_program(robot))
    full, const = registry.UNITS["taskspace"].lanes
    priority = [k for k in range(len(spec.programs)) if k != model.FULL] + [model.FULL]
    options = dict(overlap=False, full=full, allocate=True, single_writer=True,
                   lane_priority=priority, read_ports=read_ports)
    if not lane_affinity:
        options["lane_affinity"] = False
    return remembered(spec, full + const, **options), full + const


def busy_words(sch):
    """(program, lane, slot, microcode word) of every busy word of `sch`."""
    for k, prog in enumerate(sch.slots):
        for lane, slots in enumerate(prog):
            for slot, ins in enumerate(slots):
                if ins is not None:
                    yield k, lane, slot, ins


@pytest.fixture(scope="module", params=["panda", "ur5"])
def taskspace_schedule(request):
    """Without a limit on the registers read from a bank per slot (copies)."""
    return taskspace_ram_schedule(load_robot(request.param))


def test_single_writer_schedule_writes_each_register_from_one_lane(taskspace_schedule):
    sch, _ = taskspace_schedule
    assert sch.writers and all(len(w) == 1 for w in sch.writers.values())
    inputs = {k for k, r in enumerate(sch.registers) if sch.writer_lane(k) is None}
    assert inputs                                   # the inputs: written at accept only


@pytest.mark.parametrize("static_bypass", [False, True])
def test_plan_fields_address_the_register_each_microcode_word_reads(taskspace_schedule,
                                                                    static_bypass):
    """Each word's group and address name the register it reads: an input's flip-flop, a
    bank's word, or (static bypass) the result of the lane that writes that register."""
    sch, mac_lanes = taskspace_schedule
    plan = RegisterPlan.of(sch, mac_lanes, static_bypass=static_bypass)
    checked, bypassed = 0, 0
    for k, lane, slot, ins in busy_words(sch):
        f = plan.fields(ins, lane, mac_lanes, (k, slot))
        for (l, name), reg in _reads(ins, lane, mac_lanes):
            group = plan.groups[(l, name)][f[f"{name}_sel"]]
            loc = f[f"{name}_loc"]
            assert f[f"{name}_sel"] < 1 << plan.sel_bits
            if isinstance(group, Bypass):
                assert group.lane == sch.writer_lane(reg)
                bypassed += 1
                continue
            where = plan.ff_read[(l, name)] if group == FF else plan.banks[group]
            assert where[loc] == reg
            assert loc < 1 << plan.loc_bits
            checked += 1
    assert checked > 1000
    assert (bypassed > 100) == static_bypass


@pytest.mark.parametrize("static_bypass", [False, True])
def test_a_plan_refuses_a_word_without_its_place(taskspace_schedule, static_bypass):
    """A word's reads are resolved per (program, slot) (the bank, and with the static bypass
    whether the write-back serves it), so a busy word without them is refused."""
    sch, mac_lanes = taskspace_schedule
    plan = RegisterPlan.of(sch, mac_lanes, static_bypass=static_bypass)
    lane, ins = next((lane, ins) for lane, slots in enumerate(sch.slots[0])
                     for ins in slots if ins is not None)
    with pytest.raises(ValueError, match="program, slot"):
        plan.fields(ins, lane, mac_lanes)


@pytest.mark.parametrize("unit", ["pose", "acceleration", "torque"])
def test_in_order_each_read_of_a_register_with_several_writers_takes_the_bank_of_the_write_it_meets(
        unit):
    """A dataflow unit's flip-flop schedule (registers written by different lanes on
    different links) played link after link for two steps: every read of a register lands on
    the bank that holds the value the flip-flop file would deliver (the last write landing
    no later than the read's fetch), which read_sources names, and its plan gives each such
    register an address in each writer's bank."""
    import importlib
    from hw.datapath.regfile import all_reads, read_sources
    from hw.datapath.schedule import READ_SLOTS, RECIP_READ_SLOTS
    from hw.datapath.lanes import dataflow_lanes
    robot = load_robot("panda")
    spec = importlib.import_module(registry.UNITS[unit].model).unit(robot)
    full, const = dataflow_lanes(robot)[unit]
    sch = schedule(spec, full + const, full=full, overlap=False)
    lanes = full + const
    several = {r for r, w in sch.writers.items() if len(w) > 1}
    assert several, "no register with several writers: nothing to show"
    source = read_sources(sch, lanes, in_order=True)
    events, start = [], 0
    for step in range(2):
        for k, prog in enumerate(sch.slots):
            for lane, slots in enumerate(prog):
                lat = RECIP_READ_SLOTS if lane >= lanes else READ_SLOTS
                for f, ins in enumerate(slots):
                    if ins is not None and (lane >= lanes or ins.last):
                        events.append((start + f + lat + 1, 0, ("write", lane, ins.dst)))
            for key, reg in all_reads(sch, lanes, programs=[k]):
                events.append((start + key[2] + 1, 1, ("read", key, reg)))
            start += sch.lengths[k] + READ_SLOTS + 2        # the next link after the drain
    latest, bank, checked = {}, {}, 0      # reg -> write number; (lane, reg) -> write number
    for n, (_, _, ev) in enumerate(sorted(events, key=lambda e: e[:2])):
        if ev[0] == "write":
            latest[ev[2]] = bank[(ev[1], ev[2])] = n
        elif ev[2] in several and ev[2] in latest:
            assert bank.get((source[ev[1]], ev[2])) == latest[ev[2]], ev
            checked += 1
    assert checked > 10
    plan = RegisterPlan.of(sch, lanes, in_order=True)
    assert all((r, w) in plan.loc for r in several for w in sch.writers[r])


def test_banks_partition_the_written_registers_and_inputs_stay_in_flip_flops(
        taskspace_schedule):
    sch, mac_lanes = taskspace_schedule
    plan = RegisterPlan.of(sch, mac_lanes)
    banked = [r for regs in plan.banks.values() for r in regs]
    assert len(banked) == len(set(banked))
    assert set(banked) | set(plan.in_ff) == set(range(len(sch.registers)))
    assert not set(banked) & set(plan.in_ff)


def test_a_register_with_two_writer_lanes_is_refused_by_the_plan():
    spec = model.unit_spec(model.build_program(load_robot("panda")))
    full, const = registry.UNITS["taskspace"].lanes
    sch = schedule(spec, full + const, full=full, allocate=True)     # no single_writer
    with pytest.raises(ValueError, match="writers"):
        RegisterPlan.of(sch, full + const)


@pytest.fixture(scope="module", params=["panda", "ur5"])
def shared_schedule(request):
    """The task-space schedule with at most READ_PORTS registers read from a bank per slot."""
    from hw.taskspace.control_step import READ_PORTS
    return (*taskspace_ram_schedule(load_robot(request.param), READ_PORTS), READ_PORTS)


def test_each_shared_read_port_is_addressed_at_the_register_read_through_it(shared_schedule):
    """Shared read ports: every bank read goes through one of its bank's ports, and the word
    of the bank's writer lane in that slot addresses that port at exactly that register."""
    from hw.datapath.regfile import BankPort, read_address_field
    sch, mac_lanes, ports = shared_schedule
    plan = RegisterPlan.of(sch, mac_lanes, static_bypass=True, read_ports=ports)
    checked, ports_used = 0, set()
    for k, prog in enumerate(sch.slots):
        for slot in range(sch.lengths[k]):
            words = [plan.fields(prog[lane][slot], lane, mac_lanes, (k, slot))
                     for lane in range(len(prog))]
            for lane in range(len(prog)):
                ins = prog[lane][slot]
                if ins is None:
                    continue
                for (l, name), reg in _reads(ins, lane, mac_lanes):
                    group = plan.groups[(l, name)][words[lane][f"{name}_sel"]]
                    if group == FF or isinstance(group, Bypass):
                        continue
                    assert isinstance(group, BankPort) and group.lane == plan.writer_of[reg]
                    address = words[group.lane][read_address_field(group.port)]
                    assert plan.banks[group.lane][address] == reg
                    ports_used.add(group.port)
                    checked += 1
    assert checked > 1000 and ports_used == set(range(ports))


def test_shared_read_ports_refuse_a_slot_that_reads_more_registers_of_a_bank(
        taskspace_schedule):
    sch, mac_lanes = taskspace_schedule         # made without the read-port limit
    with pytest.raises(ValueError, match="read ports"):
        RegisterPlan.of(sch, mac_lanes, static_bypass=True, read_ports=1)
    with pytest.raises(ValueError, match="static bypass"):
        RegisterPlan.of(sch, mac_lanes, read_ports=3)


def _link_banks(sch, robot):
    """{register index: (bank, address)} of the task-space unit's link banks."""
    from hw.taskspace.control_step import banked_link_inputs
    index = {r: k for k, r in enumerate(sch.registers)}
    inputs = model.build_program(robot).inputs
    return {index[f]: at for f, at in banked_link_inputs(robot.n, inputs).items()}


@pytest.mark.parametrize("arm", ["panda", "ur5"])
def test_each_read_of_a_banked_input_addresses_its_bank_at_its_link(arm):
    """Input banks (the task-space unit's link banks): every read of a banked input selects
    its own bank, never a lane's write-back or a flip-flop (InputBank(k) is not Bypass(k)),
    at the input's address; the banked inputs leave the flip-flops and every other read is
    planned as without them."""
    from hw.datapath.regfile import InputBank
    from hw.taskspace.control_step import READ_PORTS
    robot = load_robot(arm)
    sch, mac_lanes = taskspace_ram_schedule(robot, READ_PORTS)
    banked = _link_banks(sch, robot)
    plain = RegisterPlan.of(sch, mac_lanes, static_bypass=True, read_ports=READ_PORTS)
    plan = RegisterPlan.of(sch, mac_lanes, static_bypass=True, read_ports=READ_PORTS,
                           input_banks=banked)
    assert banked and not set(banked) & set(plan.in_ff)
    assert set(plan.in_ff) | set(banked) == set(plain.in_ff)
    checked = 0
    for k, lane, slot, ins in busy_words(sch):
        f = plan.fields(ins, lane, mac_lanes, (k, slot))
        g = plain.fields(ins, lane, mac_lanes, (k, slot))
        for (l, name), reg in _reads(ins, lane, mac_lanes):
            group = plan.groups[(l, name)][f[f"{name}_sel"]]
            if reg in banked:
                assert type(group) is InputBank and group.bank == banked[reg][0]
                assert f[f"{name}_loc"] == banked[reg][1]
                checked += 1
                continue
            before = plain.groups[(l, name)][g[f"{name}_sel"]]
            assert type(group) is type(before) and group == before
            if group == FF:
                assert plan.ff_read[(l, name)][f[f"{name}_loc"]] == reg
            else:
                assert f[f"{name}_loc"] == g[f"{name}_loc"]
    assert checked > 100


def test_only_inputs_live_in_input_banks(taskspace_schedule):
    sch, mac_lanes = taskspace_schedule
    written = next(iter(sch.writers))
    with pytest.raises(ValueError, match="only inputs"):
        RegisterPlan.of(sch, mac_lanes, input_banks={written: (0, 0)})
