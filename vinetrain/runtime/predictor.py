"""One inference interface over the ways of running the segmenter.

    predictor = load_model("runs/x/best.pt", device="auto")   # or a .onnx file
    probabilities = predictor.predict(images)   # float N x 3 x H x W in [0, 1] -> float N x 1 x H x W in [0, 1]

Evaluation, control, simulation and benchmarks use only this, so a new backend joins in one place. ONNX files
run without torch (the runtime install, `pip install vinetrain`); checkpoints need the training extra.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib.util import find_spec
from pathlib import Path
from typing import Any, Literal, Protocol, get_args

import numpy as np

from vinetrain.core.config import check_choices
from vinetrain.core.device import check_device_name
from vinetrain.core.errors import VinetrainError
from vinetrain.core.model_files import describe_file, is_onnx_file
from vinetrain.runtime.batch import as_batch, frame_by_frame
from vinetrain.runtime.metadata import onnx_threshold, session_metadata, warn_foreign
from vinetrain.runtime.model_checks import check_model
from vinetrain.runtime.sessions import available_providers, onnx_providers, ort_session

# The engines an ONNX file runs in (checkpoints run in PyTorch): what `bench` compares.
Engine = Literal["onnxruntime", "openvino"]
# --runtime: an engine, for OpenVINO the precision of its float ops, or auto: the fastest installed one that
# computes what the file was checked to compute (resolve_runtime). The one declaration of the choice.
Runtime = Literal["auto", Engine, "openvino-bf16"]
RUNTIMES: tuple[Runtime, ...] = get_args(Runtime)
OPENVINO_PRECISIONS = {"openvino": "fp32", "openvino-bf16": "bf16"}


def check_runtime(runtime: Runtime, device: str, path: Path | None = None) -> None:
    """What the runtime, a valid choice, can run: OpenVINO runs ONNX files on the CPU."""
    if runtime in ("onnxruntime", "auto"):
        return
    if device.startswith("cuda"):
        raise VinetrainError(f"--runtime {runtime} runs on the CPU; --device {device} is ONNX Runtime's or "
                             "PyTorch's (use --device cpu or auto)")
    if path is not None and path.suffix.lower() != ".onnx":
        raise VinetrainError(f"--runtime {runtime} runs ONNX files; export {path.name} with `vinetrain export` first")


class Predictor(Protocol):
    name: str  # architecture or backend description
    input_size: tuple[int, int]  # (height, width) the model was trained at
    threshold: float  # on the probabilities, from training (or the file's metadata)

    def predict(self, images: Any) -> np.ndarray: ...


class OnnxPredictor:
    """An ONNX file in ONNX Runtime, checked against what the pipeline feeds and reads before it runs
    (vinetrain.runtime.model_checks). Files of `vinetrain export` carry their input size and threshold in their
    metadata; other files are taken at the size their input declares and the paper's threshold."""

    def __init__(self, path: Path, device: str = "cpu", threads: int | None = None) -> None:
        self.session = ort_session(path, providers=onnx_providers(device), threads=threads)
        self.metadata = session_metadata(self.session, str(path))
        fit = check_model(self.session.get_inputs(), self.session.get_outputs(), self.metadata, str(path))
        self.input_name = fit.input_name
        self.single_batch = fit.single_batch
        self.input_size = fit.input_size
        self.threshold = onnx_threshold(self.metadata)
        warn_foreign(self.metadata, str(path), self.input_size)
        self.precision = self.metadata.get("precision", "fp32")
        self.name = f"onnx:{path.name}"

    def predict(self, images: Any) -> np.ndarray:
        # The exported graph ends in the sigmoid (vinetrain.model.WithSigmoid), so outputs are probabilities.
        return frame_by_frame(lambda batch: self.session.run(None, {self.input_name: batch})[0], as_batch(images),
                              self.single_batch)


def resolve_runtime(runtime: Runtime, device: str, path: Path) -> Runtime:
    """`auto` made concrete: OpenVINO for an ONNX file on the CPU when it is installed, else ONNX Runtime.

    On both CPU families measured (docs/benchmarks.md), OpenVINO's CPU plugin runs this network's FP32 graph
    faster than ONNX Runtime's (an AVX2 AMD Zen 3: 3.9 against 5.0 ms) and is the only runtime in which an INT8
    file is faster than FP32; its FP32 output agrees with PyTorch to 1e-5, INT8 files keep 7-bit weights so that
    their parity holds on every CPU class (vinetrain.core.cpu), and an FP16 file's float16 ops run in float32
    there (nearer PyTorch, not farther). A GPU stays ONNX Runtime's.
    """
    if runtime != "auto":
        return runtime
    if path.suffix.lower() != ".onnx" or device.startswith("cuda") or find_spec("openvino") is None:
        return "onnxruntime"
    if device == "auto" and "CUDAExecutionProvider" in available_providers():
        return "onnxruntime"
    return "openvino"


@dataclass(frozen=True)
class ModelSpec:
    """Which model runs, and how: a vinetrain checkpoint (.pt) or an ONNX file (.onnx); the device; `runtime`
    (RUNTIMES: ONNX files in ONNX Runtime, or in OpenVINO on the CPU with float ops in fp32 or bf16); `threads`,
    the runtime's CPU threads (None: its default, one per core; for a checkpoint, PyTorch's, which is
    process-wide). Checked when made, so that a command refuses a bad one before any work."""

    path: Path
    device: str = "auto"
    runtime: Runtime = "onnxruntime"
    threads: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "path", Path(self.path))
        check_device_name(self.device)
        check_choices("model spec", self)
        check_runtime(self.runtime, self.device, self.path)
        if self.threads is not None and self.threads < 1:
            raise VinetrainError(f"--threads {self.threads}: give 1 or more CPU threads, or leave it unset (the "
                                 "runtime's default)")


def load_model(model: ModelSpec | str | Path, device: str = "auto", runtime: Runtime = "onnxruntime",
               threads: int | None = None) -> Predictor:
    """A Predictor for `model` (a ModelSpec; a path with `device`, `runtime` and `threads` makes one), refused
    with VinetrainError before any frame when the file is not what its suffix says or does not fit the
    pipeline."""
    spec = model if isinstance(model, ModelSpec) else ModelSpec(Path(model), device, runtime, threads)
    path, device, threads = spec.path, spec.device, spec.threads
    runtime = resolve_runtime(spec.runtime, device, path)
    if path.suffix.lower() == ".onnx":
        if not path.is_file():
            raise VinetrainError(f"{path}: ONNX file not found")
        if not is_onnx_file(path):  # before the runtime, whose protobuf error does not say what the file is
            raise VinetrainError(f"{path}: not an ONNX model: {describe_file(path)}")
        if runtime == "onnxruntime":
            return OnnxPredictor(path, device, threads)
        from vinetrain.runtime.openvino_predictor import OpenVinoPredictor

        return OpenVinoPredictor(path, OPENVINO_PRECISIONS[runtime], threads)
    from vinetrain.runtime.torch_predictor import load_checkpoint_predictor

    return load_checkpoint_predictor(path, device, threads)
