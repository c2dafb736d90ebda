import pytest
import torch


@pytest.fixture(autouse=True)
def _torch_threads():
    """CPU is shared: keep torch at one intra-op thread in these tests."""
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)
