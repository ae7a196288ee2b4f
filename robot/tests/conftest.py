"""The simulator's tests share a process with tests that train."""

import pytest
import torch

from robot.task import StackingTask
from robot.teacher import HOME, Teacher

# A MuJoCo renderer created before the first torch.optim.Adam (which imports torch._dynamo) makes that Adam
# segfault (torch 2.15, MuJoCo 4.0, Mesa EGL); creating one here, at collection, makes any test order safe.
torch.optim.Adam([torch.zeros(1, requires_grad=True)])


@pytest.fixture(scope="module")
def task():
    task = StackingTask()
    yield task
    task.close()


@pytest.fixture(scope="module")
def demo_c(task):
    """The teacher's lesson at C, no jitter."""
    task.reset("C", HOME)
    return Teacher().run(task, "C")
