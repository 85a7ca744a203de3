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
