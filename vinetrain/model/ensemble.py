"""Networks whose mean probability is one network's output: on real rows two networks trained on other sites
beat either alone (docs/real_rows.md)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

# The mean probability turned back into a logit (every vinetrain network returns logits); clamped so that a
# certain pixel gives a finite logit.
_EPS = 1e-6


class MeanOfNetworks(nn.Module):
    def __init__(self, members: Sequence[nn.Module]) -> None:
        super().__init__()
        self.members = nn.ModuleList(members)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        mean = torch.stack([torch.sigmoid(member(x).float()) for member in self.members]).mean(0)
        return torch.logit(mean, eps=_EPS)


def backbones(model: nn.Module) -> list[nn.Module]:
    """The backbone of each network in `model` (one, or each member's)."""
    networks = list(model.members) if isinstance(model, MeanOfNetworks) else [model]
    return [network.get_submodule("backbone") for network in networks]
