import os

import torch
from hypothesis import settings

# Tests share a small machine: quiet progress bars, few threads.
os.environ["VINETRAIN_PROGRESS"] = "0"
torch.set_num_threads(1)  # two OpenMP threads on a busy 2-core machine run 10x slower, not faster

# In CI, property tests draw the same examples every run: a red build then always means a changed program.
settings.register_profile("ci", derandomize=True, deadline=None)
if os.environ.get("CI"):
    settings.load_profile("ci")
