"""Shared test settings."""

import pytest
import torch


@pytest.fixture(autouse=True, scope="session")
def one_thread():
    """One torch thread for the whole suite: the test tensors are tiny, and on a shared 2-core machine a second
    intra-op thread only contends (20× slower here). It also sizes MujocoSim's rollout pool."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
