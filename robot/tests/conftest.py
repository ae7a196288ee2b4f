"""The simulator's tests share a process with tests that train."""

import torch

# A MuJoCo renderer created before the first torch.optim.Adam (which imports torch._dynamo) makes that Adam
# segfault (torch 2.15, MuJoCo 4.0, Mesa EGL); creating one here, at collection, makes any test order safe.
torch.optim.Adam([torch.zeros(1, requires_grad=True)])
