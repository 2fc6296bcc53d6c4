import os
import warnings

import pytest
import torch

torch.set_num_threads(1)
os.environ.setdefault("HYDRA_FULL_ERROR", "1")
warnings.filterwarnings("ignore")

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture
def repo_root():
    return REPO
