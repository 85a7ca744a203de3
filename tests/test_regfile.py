"""The RAM register file's plan (hw/datapath/regfile.py), in plain Python: one writer lane per
register, and microcode fields that address exactly the register each word reads."""
import pytest

from golden.fixed.taskspace import control_step as model
from golden.robot import load_robot
from hw import registry
from hw.datapath.regfile import FF, Bypass, RegisterPlan, _reads
from hw.datapath.schedule import schedule


def _taskspace_schedule(robot_name, read_ports=None):
    """(schedule, MAC lanes) of the robot's task-space program, as TaskSpaceUnit makes it."""
    spec = model.unit_spec(model.build_program(load_robot(robot_name)))
    full, const = registry.UNITS["taskspace"].lanes
    priority = [k for k in range(len(spec.programs)) if k != model.FULL] + [model.FULL]
    sch = schedule(spec, full + const, full=full, allocate=True, single_writer=True,
                   lane_priority=priority, read_ports=read_ports)
    return sch, full + const


@pytest.fixture(scope="module", params=["panda", "ur5"])
def taskspace_schedule(request):
    """Without a limit on the registers read from a bank per slot (copies)."""
    return _taskspace_schedule(request.param)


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
    for k, prog in enumerate(sch.slots):
        for lane, slots in enumerate(prog):
            for slot, ins in enumerate(slots):
                if ins is None:
                    continue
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


def test_a_static_bypass_plan_refuses_a_word_without_its_place(taskspace_schedule):
    sch, mac_lanes = taskspace_schedule
    plan = RegisterPlan.of(sch, mac_lanes, static_bypass=True)
    lane, ins = next((lane, ins) for lane, slots in enumerate(sch.slots[0])
                     for ins in slots if ins is not None)
    with pytest.raises(ValueError, match="program, slot"):
        plan.fields(ins, lane, mac_lanes)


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
    return (*_taskspace_schedule(request.param, READ_PORTS), READ_PORTS)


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
