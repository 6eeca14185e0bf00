import os

import torch

# Tests share a small machine: quiet progress bars, few threads.
os.environ["VINETRAIN_PROGRESS"] = "0"
torch.set_num_threads(1)  # two OpenMP threads on a busy 2-core machine run 10x slower, not faster
