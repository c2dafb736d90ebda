"""Keep torch at one thread in the agent tests (the CPU is shared)."""

import pytest
import torch


@pytest.fixture(autouse=True)
def _torch_threads():
    prev = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(prev)
