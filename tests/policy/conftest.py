"""Fixtures of the policy tests: one tiny real Lift demo file (random-action rollouts)."""

from __future__ import annotations

import pytest
import torch



@pytest.fixture(scope="session")
def demo_file(tmp_path_factory):
    from helpers import write_random_demo_file

    # Lengths: a normal episode, one just long enough, one shorter than a window (padded).
    return write_random_demo_file(tmp_path_factory.mktemp("demos") / "lift_random.hdf5",
                                  lengths=(40, 9, 5), seed=0)


@pytest.fixture(autouse=True)
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
