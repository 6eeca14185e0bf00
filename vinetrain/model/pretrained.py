"""Initial weights for transfer learning: ImageNet weights, a local state-dict file, a vinetrain checkpoint, or none.

A state dict's weights are matched by name against torchvision's MobileNetV3-Large (`features.*` keys), so a file
saved from `torchvision.models.mobilenet_v3_large().state_dict()` gives the backbone. A vinetrain checkpoint
(`vinetrain train` or `vinetrain pretrain`) gives the whole network, head included, and must therefore be of the
architecture being trained: its head is what a fine-tune on a few frames cannot afford to learn again.
"""

from __future__ import annotations

import urllib.error
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import nn
from torchvision.models import MobileNet_V3_Large_Weights

from vinetrain.core.errors import VinetrainError
from vinetrain.model.checkpoint import FORMAT, read_torch_file, restore_model

IMAGENET = MobileNet_V3_Large_Weights.IMAGENET1K_V1
# Key prefixes under which a MobileNetV3-Large backbone appears in files we accept.
_SOURCE_PREFIXES = ("features.", "backbone.features.", "net.backbone.", "backbone.")


@dataclass
class LoadReport:
    source: str
    loaded: int = 0
    missing: list[str] = field(default_factory=list)  # backbone keys the file did not provide
    mismatched: list[str] = field(default_factory=list)  # same name, different shape
    unused: int = 0  # keys of the file the backbone does not have (e.g. layers after the tap, the classifier)
    part: str = "backbone"  # or "network": a checkpoint's every tensor

    def summary(self) -> str:
        text = f"{self.source}: loaded {self.loaded} {self.part} tensors"
        if self.unused:
            text += f", ignored {self.unused} keys the model does not use"
        if self.missing:
            text += f"; {len(self.missing)} backbone tensors not in the file (e.g. {self.missing[0]})"
        if self.mismatched:
            text += f"; {len(self.mismatched)} shape mismatches (e.g. {self.mismatched[0]})"
        return text


def imagenet_state_dict() -> dict[str, torch.Tensor]:
    """torchvision's ImageNet weights, downloaded once into the torch hub cache."""
    try:
        return IMAGENET.get_state_dict(progress=True, check_hash=True)
    except (urllib.error.URLError, ConnectionError, TimeoutError) as exc:
        cache = Path(torch.hub.get_dir()) / "checkpoints" / Path(IMAGENET.url).name
        raise VinetrainError(
            f"cannot download the ImageNet weights ({exc}). Offline, either copy {IMAGENET.url} to {cache}, "
            "or pass a local state dict with `--pretrained PATH` (e.g. saved from "
            "torchvision.models.mobilenet_v3_large(weights='IMAGENET1K_V1').state_dict()), "
            "or train from scratch with `--pretrained none`"
        ) from exc


def read_pretrained(path: str | Path) -> dict:
    """The file's content: a vinetrain checkpoint (its `format` key says so) or a state dict."""
    path = Path(path)
    if not path.is_file():
        raise VinetrainError(f"--pretrained {path}: file not found (or use 'imagenet' or 'none')")
    state = read_torch_file(path, "state dict", label=f"--pretrained {path}")
    if isinstance(state, dict) and state.get("format") == FORMAT:
        return state
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise VinetrainError(f"--pretrained {path}: expected a dict of tensors (a state dict) or a vinetrain "
                             "checkpoint")
    return state


def load_whole(model: nn.Module, arch: str, checkpoint: dict, source: str) -> LoadReport:
    """Every tensor of vinetrain checkpoint `checkpoint` into `model`, a fresh `arch` network."""
    if checkpoint.get("arch") != arch:
        raise VinetrainError(f"--pretrained {source}: a {checkpoint.get('arch')!r} checkpoint cannot start a "
                             f"{arch!r} network (train with --model {checkpoint.get('arch')}, or pretrain with a "
                             f"recipe whose model is {arch!r})")
    if checkpoint.get("channels"):
        raise VinetrainError(f"--pretrained {source}: a pruned checkpoint; fine-tune it with `vinetrain prune "
                             "--finetune-epochs N` instead")
    restore_model(checkpoint, f"--pretrained {source}", model)
    return LoadReport(source=source, loaded=len(checkpoint["model"]), part="network")


def _as_features(state: dict[str, torch.Tensor]) -> tuple[dict[str, torch.Tensor], int]:
    """Keys relative to `features` (e.g. '7.block.0.0.weight') and the count of keys with no such prefix."""
    for prefix in _SOURCE_PREFIXES:
        found = {k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}
        if found:
            return found, len(state) - len(found)
    return {}, len(state)


def load_backbone(model: nn.Module, state: dict[str, torch.Tensor], source: str) -> LoadReport:
    """Copy the matching tensors of `state` into `model`'s backbone; raise if none match."""
    features, unused = _as_features(state)
    prefix: str = model.backbone_state_prefix()  # type: ignore[operator]  # each of vinetrain.model's has it
    own = {k[len(prefix):]: v for k, v in model.state_dict().items() if k.startswith(prefix)}
    report = LoadReport(source=source, unused=unused + len(set(features) - set(own)))
    matched = {}
    for key, target in own.items():
        if key not in features:
            report.missing.append(key)
        elif features[key].shape != target.shape:
            report.mismatched.append(f"{key} {tuple(features[key].shape)} vs {tuple(target.shape)}")
        else:
            matched[prefix + key] = features[key]
    if not matched:
        raise VinetrainError(f"{source}: no tensor matches the MobileNetV3-Large backbone (is it another network?)")
    model.load_state_dict(matched, strict=False)
    report.loaded = len(matched)
    return report


def pretrained_members(pretrained: str) -> int:
    """Networks in `pretrained` (a `TrainConfig.pretrained` value): a vinetrain checkpoint's `members`, else 1."""
    if pretrained in ("none", "imagenet"):
        return 1
    state = read_pretrained(pretrained)
    return int(state.get("members", 1)) if state.get("format") == FORMAT else 1


def init_weights(model: nn.Module, arch: str, pretrained: str) -> LoadReport | None:
    """`pretrained` is 'imagenet', 'none', a state-dict file (the backbone) or a vinetrain checkpoint of network
    `arch` (all of it)."""
    if pretrained == "none":
        return None
    if pretrained == "imagenet":
        return load_backbone(model, imagenet_state_dict(), f"ImageNet ({IMAGENET.url})")
    state = read_pretrained(pretrained)
    if state.get("format") == FORMAT:
        return load_whole(model, arch, state, str(pretrained))
    return load_backbone(model, state, str(pretrained))
