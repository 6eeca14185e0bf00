"""Which ONNX Runtime providers `--device` picks for an ONNX file: no torch involved, so a robot's runtime
install chooses CUDA from what its ONNX Runtime build has, and a GPU asked for is never a silent CPU run."""

from __future__ import annotations

import pytest

from vinetrain.core.device import check_device_name
from vinetrain.core.errors import VinetrainError
from vinetrain.runtime import sessions

CPU, CUDA = "CPUExecutionProvider", "CUDAExecutionProvider"


@pytest.mark.parametrize(("available", "device", "expected"), [
    ([CPU], "cpu", (CPU,)),
    ([CPU], "auto", (CPU,)),
    ([CUDA, CPU], "cpu", (CPU,)),
    ([CUDA, CPU], "auto", (CUDA, CPU)),
    ([CUDA, CPU], "cuda", ((CUDA, {"device_id": 0}), CPU)),
    ([CUDA, CPU], "cuda:1", ((CUDA, {"device_id": 1}), CPU)),
])
def test_providers_follow_the_device_and_what_onnx_runtime_has(monkeypatch, available, device, expected):
    monkeypatch.setattr(sessions, "available_providers", lambda: available)
    assert sessions.onnx_providers(device) == expected


def test_a_gpu_asked_for_without_cuda_is_refused(monkeypatch):
    monkeypatch.setattr(sessions, "available_providers", lambda: [CPU])
    with pytest.raises(VinetrainError, match="--device cuda:0: this ONNX Runtime has no CUDA provider"):
        sessions.onnx_providers("cuda:0")


@pytest.mark.parametrize("name", ["gpu", "cuda:", "cuda:x", "CPU"])
def test_device_names_are_checked(name):
    with pytest.raises(VinetrainError, match="choose one of auto, cpu, cuda"):
        check_device_name(name)
