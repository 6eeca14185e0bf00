import os

import torch

# Tests share a small machine: quiet progress bars, few threads.
os.environ["VINETRAIN_PROGRESS"] = "0"
torch.set_num_threads(min(2, torch.get_num_threads()))
