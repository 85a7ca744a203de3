"""Shared test helpers."""
import pytest


@pytest.fixture(scope="session")
def tiny_policy():
    """make(seed) -> (one test demonstration per family generated with `seed`, an untrained
    5-step Corki policy seeded with `seed`): small enough for closed-loop tests."""
    def make(seed):
        import torch
        from policy import data
        from policy.model import PolicyConfig, TrajectoryPolicy
        print(f"data seed {seed}, torch seed {seed}")
        ds = data.generate(seed, {"test": 1})["test"]
        torch.manual_seed(seed)
        return ds, TrajectoryPolicy(PolicyConfig(take=5, token_dim=16, hidden=32, layers=1,
                                                 head_hidden=32)).eval()
    return make


# The runs that build or simulate a whole design, longest first, each start spread so that
# two runs needing the same build (a file lock in sim/runner.py) do not start together: the
# two pytest-xdist workers (make test: -n 2) begin with these and then share the short tests,
# instead of one worker meeting a 5-minute run at the end while the other idles. A name not
# found here keeps its place after them (the order is a schedule, not a selection).
HEAVY_FIRST = (
    "tests/test_bad_input.py::test_rtl_clamps_and_flags",            # corki_axi, Verilator
    "tests/test_sim_step.py::test_step_bit_exact_flags_and_torque_within_spec[verilator]",
    "tests/test_sim_chain.py::test_chain_bit_exact_and_within_tolerance_under_backpressure",
    "tests/test_sim_step.py::test_step_bit_exact_flags_and_torque_within_spec[icarus]",
    "tests/test_closed_loop.py::test_rtl_in_the_loop",
    "tests/test_sim_step.py::test_trajectory_mode_steps",
    "tests/test_cpu_baseline.py",
    "tests/test_sim_units.py",
    "tests/test_soak.py::test_a_short_soak",
    "tests/test_sim_axi.py",
    "tests/test_closed_loop.py",
    "tests/test_host_registers.py::test_verilog_register_walk",
    "tests/test_sim_verdict.py::test_summary_exit_code",
    "tests/test_formal.py",
)


def pytest_collection_modifyitems(config, items):
    def rank(item):
        for k, prefix in enumerate(HEAVY_FIRST):
            if item.nodeid.startswith(prefix):
                return k
        return len(HEAVY_FIRST)
    items.sort(key=rank)            # stable: within a rank the collection order stays
