"""The formal proofs of sim/formal.py at their fast depths (make formal runs the full ones).

Each test runs one harness through yowasp-sby in each of its modes: bmc (to its fast depth)
or, for the harnesses with an inductive invariant, prove (k-induction: unbounded), then cover
(every Cover reached, so the assertions are not vacuous). The last tests show that a harness
can fail: a source that drops valid before ready fails the stream-protocol proof, the same
source made correct passes it. The two trajectory-unit proofs (40-90 s each) and their broken
twin are in the slow set (`make test-all`; `make formal` runs every harness).
"""
import pytest
from amaranth.hdl import Mux

from sim import formal

why = formal.available()
pytestmark = pytest.mark.skipif(why is not None, reason=f"formal tools missing: {why}")


def _prove(tmp_path, *names):
    results = formal.run(list(names), fast=True, out=tmp_path, quiet=True)
    assert {(r.name, r.mode) for r in results} == {
        (n, mode) for n in names for mode in formal.PROOFS[n].modes}
    bad = [f"{r.name} {r.mode} depth {r.depth}: {r.detail}" for r in results if not r.ok]
    assert not bad, "\n".join(bad)


def _broken(tmp_path, monkeypatch, module, cls, harness, mutate, name, bmc_depth=None):
    """Run `harness`'s prove (or, given bmc_depth, a bmc that deep) with `module.cls` replaced
    by a subclass whose elaborate adds `mutate(self, m)` after the unit's own logic (a later
    comb assignment wins); returns the sby result."""
    base = getattr(module, cls)

    class Broken(base):
        def elaborate(self, platform):
            m = super().elaborate(platform)
            mutate(self, m)
            return m
    monkeypatch.setattr(module, cls, Broken)
    d = formal.write_il(formal.PROOFS[harness].build(), name, tmp_path)
    if bmc_depth is not None:
        return formal.run_sby(d, name, "bmc", bmc_depth)
    return formal.run_sby(d, name, "prove", formal.PROOFS[harness].fast)


def test_stream_fork_gives_each_item_once_to_each_branch_that_needs_it(tmp_path):
    _prove(tmp_path, "stream_fork")


@pytest.mark.parametrize("depth", [1, 2, 4, 8])
def test_fifo_loses_duplicates_and_reorders_nothing(tmp_path, depth):
    _prove(tmp_path, f"fifo_d{depth}")


def test_filter_queue_drops_only_unwanted_items_and_keeps_the_order_of_the_rest(tmp_path):
    _prove(tmp_path, "filter_queue")


@pytest.mark.parametrize("flaw", ["offers a dropped item", "drops the head while o stalls"])
def test_filter_queue_proof_fails_on_a_broken_queue(tmp_path, monkeypatch, flaw):
    """The filter_queue proof can fail: a queue whose o.valid ignores keep (a dropped item
    reaches the consumer), and one that pops its head whether or not o took it (a kept item
    lost under back-pressure), each fail it with a base-case trace."""
    from hw.datapath import filter_queue

    def broken(self, m):
        if flaw == "offers a dropped item":
            m.d.comb += self.o.valid.eq(self.queue.r_rdy)
        else:
            m.d.comb += self.queue.r_en.eq(1)
    r = _broken(tmp_path, monkeypatch, filter_queue, "FilterQueue", "filter_queue", broken,
                "filter_queue_broken")
    assert r.detail.startswith("FAIL"), r.detail


@pytest.mark.parametrize("n", [2, 3])
def test_line_buffer_reverses_each_step_and_loses_nothing(tmp_path, n):
    _prove(tmp_path, f"line_buffer_n{n}")


def test_scratchpad_keeps_each_steps_poses_until_the_step_after_next(tmp_path):
    _prove(tmp_path, "scratchpad")


def test_scratchpad_proof_fails_when_the_bank_does_not_flip(tmp_path, monkeypatch):
    """The scratchpad proof can fail: the same harness on a scratchpad whose bank never
    flips (step 1 overwrites step 0's poses) finds the overwrite."""
    from amaranth.hdl import Module
    from hw.dataflow import scratchpad as sp_mod

    class Stuck(sp_mod.Scratchpad):
        def elaborate(self, platform):
            m = Module()
            m.submodules.mem = mem = sp_mod.memory.Memory(shape=self.pose.shape(),
                                                          depth=2 * self.n, init=[])
            wp, rp = mem.write_port(), mem.read_port()
            m.d.comb += [wp.addr.eq(self.link), wp.data.eq(self.pose), wp.en.eq(self.write),
                         rp.addr.eq(self.addr), rp.en.eq(1), self.data.eq(rp.data)]
            m.d.sync += self.done.eq(self.write & (self.link == self.n - 1))
            return m
    monkeypatch.setattr(sp_mod, "Scratchpad", Stuck)
    results = formal.run(["scratchpad"], fast=True, out=tmp_path, quiet=True)
    # FAIL, not UNKNOWN: the base case found a real trace (not only the induction step)
    assert any(r.mode == "prove" and r.detail.startswith("FAIL") for r in results)


@pytest.mark.parametrize("name", ["seq_reuse", "seq_no_reuse", "seq_unpipelined"])
def test_sequencer_issues_each_step_once_in_order_within_its_bound(tmp_path, name):
    _prove(tmp_path, name)


@pytest.mark.parametrize("name", ["unit_overlap", "unit_plain"])
def test_program_unit_keeps_order_loses_nothing_and_idles_within_its_bound(tmp_path, name):
    _prove(tmp_path, name)


def test_input_banks_give_each_item_the_words_as_they_were_at_its_acceptance(tmp_path):
    _prove(tmp_path, "unit_banks")


def test_input_bank_proof_fails_when_a_bank_is_written_while_an_item_issues(tmp_path):
    """The unit_banks proof can fail: without the producer's rule (no write while an item
    issues), a word the item reads slots after its acceptance is caught changing under it."""
    d = formal.write_il(formal._unit_banks(guarded=False), "banks_unguarded", tmp_path)
    r = formal.run_sby(d, "banks_unguarded", "bmc", formal.PROOFS["unit_banks"].fast)
    assert not r.ok and r.detail.startswith("FAIL"), r.detail
    assert "Assert failed" in r.detail, r.detail


@pytest.mark.parametrize("name", ["seq_reset", "unit_reset", "reset_idle", "reset_idle_taskspace",
                                  "reset_idle_host"])
def test_reset_returns_the_unit_to_idle(tmp_path, name):
    _prove(tmp_path, name)


@pytest.mark.parametrize("name", ["step_seq", "step_seq_n3"])
def test_step_sequencer_issues_each_steps_programs_once_in_order_within_its_bound(tmp_path,
                                                                                  name):
    _prove(tmp_path, name)


@pytest.mark.slow                   # about 75 s: the trajectory unit's engine, RAM and multiplier
def test_trajectory_unit_reset_returns_it_to_idle(tmp_path):
    _prove(tmp_path, "reset_idle_trajectory")


def test_step_sequencer_reset_returns_it_to_idle(tmp_path):
    _prove(tmp_path, "step_seq_reset")


@pytest.mark.parametrize("fault", ["groups_miswired", "tail_repeated"])
def test_step_sequencer_proof_fails_when_a_segment_is_skipped_or_the_tail_repeated(tmp_path,
                                                                                  fault):
    """The step_seq proof can fail: a sequencer whose decision bits pick the wrong groups'
    segments (J's bit runs M: one segment skipped, another run) or whose split tail issues
    TAIL_EE twice (TAIL_H's index made TAIL_EE's) is caught by its item-order check."""
    from golden.fixed.taskspace import control_step as model
    from golden.fixed.taskspace.gate import GROUP_NAMES as g
    from hw.taskspace.step_sequencer import StepSequencer
    broken = {"groups_miswired": lambda n: StepSequencer(n, groups=(g[1], g[0], *g[2:])),
              "tail_repeated": lambda n: StepSequencer(n, tail_h=model.TAIL_EE)}[fault]
    d = formal.write_il(formal._step_seq(2, sequencer=broken), fault, tmp_path)
    r = formal.run_sby(d, fault, "bmc", formal.PROOFS["step_seq"].fast)
    assert not r.ok and r.detail.startswith("FAIL"), r.detail
    assert "Assert failed" in r.detail, r.detail


def test_step_sequencer_proof_fails_when_the_gather_ignores_busy_link_banks(tmp_path):
    """The step_seq proof sees banks_free: a sequencer that gathers as soon as the poses are
    done, whether or not the task-space unit still reads its link banks, is caught."""
    from amaranth.hdl import Const
    from hw.taskspace.step_sequencer import StepSequencer

    class IgnoresBanks(StepSequencer):
        def elaborate(self, platform):
            port, self.banks_free = self.banks_free, Const(1)
            try:
                return super().elaborate(platform)
            finally:
                self.banks_free = port

    d = formal.write_il(formal._step_seq(2, sequencer=IgnoresBanks), "banks_ignored", tmp_path)
    r = formal.run_sby(d, "banks_ignored", "bmc", formal.PROOFS["step_seq"].fast)
    assert not r.ok and r.detail.startswith("FAIL"), r.detail
    assert "Assert failed" in r.detail, r.detail


def test_reciprocal_holds_its_output_and_keeps_every_item_under_any_stalls(tmp_path):
    _prove(tmp_path, "reciprocal")


def test_sincos_unit_keeps_order_and_loses_nothing_under_any_stalls(tmp_path):
    _prove(tmp_path, "sincos")


def test_iterative_sincos_unit_holds_one_angle_and_loses_nothing_under_any_stalls(tmp_path):
    _prove(tmp_path, "sincos_iterative")


def test_sincos_bank_gives_its_units_results_in_order_and_loses_nothing(tmp_path):
    _prove(tmp_path, "sincos_bank")


@pytest.mark.parametrize("flaw", ["takes from the next unit too early",
                                  "offers every unit's angle to one"])
def test_sincos_bank_proof_fails_on_a_broken_bank(tmp_path, monkeypatch, flaw):
    """The sincos_bank proof can fail: a bank that turns to the next unit when an angle comes
    in instead of when a result leaves (results out of order, or lost) fails it with a
    base-case trace; one that also gives each angle to unit 0 when that unit is free (an
    angle taken twice) fails a 40-cycle bmc (the duplicate needs a whole CORDIC pass to
    leave)."""
    from hw.datapath import sincos

    def broken(self, m):
        if flaw == "takes from the next unit too early":
            with m.If(self.i.valid & self.i.ready):
                m.d.sync += self.get.eq(Mux(self.get == len(self.units) - 1, 0, self.get + 1))
        else:
            m.d.comb += self.units[0].i.valid.eq(self.i.valid)
    r = _broken(tmp_path, monkeypatch, sincos, "SinCosBank", "sincos_bank", broken,
                "sincos_bank_broken", None if flaw.startswith("takes") else 40)
    assert r.detail.startswith("FAIL"), r.detail


def test_frame_in_offers_a_step_only_for_a_whole_frame_with_its_checksum(tmp_path):
    _prove(tmp_path, "frame_in")


def test_frame_out_sends_each_result_as_one_sealed_frame(tmp_path):
    _prove(tmp_path, "frame_out")


def test_frame_in_proof_fails_when_two_words_of_a_frame_are_swapped(tmp_path, monkeypatch):
    """The frame_in proof checks each word's place: a FrameIn that puts a frame's first two
    words in each other's fields fails."""
    from hw.host import frames
    first, second = frames.state_words(1, False)[:2]

    def swapped(self, m):
        out = self.steps.payload
        m.d.comb += [getattr(out, first[0])[first[1]].eq(self.buf[1]),
                     getattr(out, second[0])[second[1]].eq(self.buf[0])]
    r = _broken(tmp_path, monkeypatch, frames, "FrameIn", "frame_in", swapped,
                "frame_in_swapped", 12)
    assert not r.ok and r.detail.startswith("FAIL"), r.detail
    assert "Assert failed" in r.detail, r.detail


def test_frame_out_proof_fails_when_two_words_of_a_frame_are_swapped(tmp_path, monkeypatch):
    """The frame_out proof checks each word's place: a FrameOut that sends tau[0] and flags
    in each other's place (its checksum over the words as sent, so still sealed) fails."""
    from amaranth.hdl import Array, Mux
    from hw.host import frames

    def swapped(self, m):
        k, w = self.k, self.frame
        m.d.comb += self.o.payload.data.eq(Mux(k == 1, w[2], Mux(k == 2, w[1], Mux(
            k == self.words - 1, self.crc_unit.crc, Array(w)[k]))))
    r = _broken(tmp_path, monkeypatch, frames, "FrameOut", "frame_out", swapped,
                "frame_out_swapped", 12)
    assert not r.ok and r.detail.startswith("FAIL"), r.detail
    assert "Assert failed" in r.detail, r.detail


def test_gate_gives_one_held_decision_per_state_at_its_latency(tmp_path):
    _prove(tmp_path, "gate")


def test_gate_proof_fails_when_a_state_is_accepted_while_a_decision_waits(tmp_path,
                                                                         monkeypatch):
    """A gate that takes the next q while its decision still waits (two states, one
    decision register) does not pass: its induction cannot close."""
    from hw.taskspace import gate

    def eager(self, m):
        m.d.comb += self.q.ready.eq(~self.running & ~self.deciding)
    r = _broken(tmp_path, monkeypatch, gate, "GateUnit", "gate", eager, "gate_eager")
    assert not r.ok, r.detail


def test_dataflow_result_is_held_whole_and_joined_once_per_step(tmp_path):
    _prove(tmp_path, "result_collector")


def test_result_proof_fails_when_cycles_run_on_while_the_result_waits(tmp_path, monkeypatch):
    """The collector before its fix: `cycles` was now - stamp in every cycle, so a stalled
    result's payload changed each cycle (and back-pressure counted as latency)."""
    from hw.dataflow import result

    def running(self, m):
        m.d.comb += self.result.payload.cycles.eq(self.now - self.stamp.payload)
    r = _broken(tmp_path, monkeypatch, result, "ResultCollector", "result_collector", running,
                "result_running")
    assert not r.ok and r.detail.startswith("FAIL"), r.detail


def test_step_result_is_held_whole_and_carries_its_own_stamp(tmp_path):
    _prove(tmp_path, "step_result")


def test_step_result_proof_fails_when_tau_leaves_without_its_stamp(tmp_path, monkeypatch):
    """A join that lets the output stage's item go while no stamp is there loses a result."""
    from hw.taskspace import output

    def unjoined(self, m):
        m.d.comb += self.output.o.ready.eq(self.result.ready)
    r = _broken(tmp_path, monkeypatch, output, "StepResult", "step_result", unjoined,
                "step_unjoined")
    assert not r.ok and r.detail.startswith("FAIL"), r.detail


@pytest.mark.slow                   # 40-75 s: make formal runs it too
def test_trajectory_unit_gives_one_held_target_item_per_tick(tmp_path):
    _prove(tmp_path, "trajectory")


@pytest.mark.slow                   # the same 40-75 s prove as the proof itself
def test_trajectory_proof_fails_when_a_tick_is_taken_while_one_is_in_flight(tmp_path,
                                                                           monkeypatch):
    """A trajectory unit whose tick input ignores the tick in flight (its targets would
    overwrite the engine's registers) fails the proof."""
    from hw.taskspace import trajectory

    def eager(self, m):
        m.d.comb += self.tick.ready.eq(self.engine.i.ready)
    r = _broken(tmp_path, monkeypatch, trajectory, "TrajectoryUnit", "trajectory", eager,
                "trajectory_eager")
    assert not r.ok, r.detail


def test_every_proof_is_run_by_a_test():
    """Every harness sim/formal.py registers is run by a test here (at its fast depth; the
    slow set's included)."""
    import re
    from pathlib import Path
    text = Path(__file__).read_text()
    named = set(re.findall(r'"([a-z0-9_]+)"', text))
    named |= {f"fifo_d{d}" for d in (1, 2, 4, 8)} | {f"line_buffer_n{n}" for n in (2, 3)}
    assert set(formal.PROOFS) <= named, sorted(set(formal.PROOFS) - named)


def test_axi_lite_answers_each_request_once_within_its_latency(tmp_path):
    _prove(tmp_path, "axi_lite")


def test_axi_lite_proof_fails_when_a_write_is_answered_twice(tmp_path, monkeypatch):
    """The unbounded AXI-Lite proof can fail: a slave that offers B again after an OKAY was
    taken (one request, two responses) is caught by the induction's base case."""
    from hw.host import axi_lite

    def twice(self, m):
        bus = self.axil
        with m.If(bus.bvalid & bus.bready & (bus.bresp == axi_lite.RESP_OKAY)):
            m.d.sync += bus.bvalid.eq(1)
    r = _broken(tmp_path, monkeypatch, axi_lite, "AxiLiteRegisters", "axi_lite", twice,
                "axi_twice")
    assert not r.ok and r.detail.startswith("FAIL"), r.detail


def test_a_source_that_drops_valid_before_ready_fails_the_stream_proof(tmp_path):
    d = formal.write_il(formal.broken_source(drop=True), "broken_source", tmp_path)
    r = formal.run_sby(d, "broken_source", "bmc", 6)
    assert not r.ok and r.detail.startswith("FAIL"), r.detail
    assert "Assert failed" in r.detail or "failed assertion" in r.detail, r.detail


def test_the_same_source_holding_valid_passes_it(tmp_path):
    d = formal.write_il(formal.broken_source(drop=False), "fixed_source", tmp_path)
    assert formal.run_sby(d, "fixed_source", "bmc", 6).ok


def test_cli_lists_every_proof(capsys):
    assert formal.main(["--list"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in formal.PROOFS)
