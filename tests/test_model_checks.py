"""A model is checked against what the pipeline feeds and reads when it is loaded, before the first frame:
input float32 N x 3 x H x W, one output channel at the input's size, the size its vinetrain metadata records
agreeing with the declared one; and a file is refused when it is not the kind of model its suffix says."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from onnx_models import conv_model

from vinetrain.core.errors import VinetrainError
from vinetrain.core.model_files import describe_file, is_onnx_file
from vinetrain.runtime.model_checks import check_model
from vinetrain.runtime.predictor import load_model


def test_a_fitting_model_runs_at_its_declared_size(tmp_path):
    predictor = load_model(conv_model(tmp_path / "m.onnx", (1, 3, 24, 40)), "cpu")
    assert predictor.input_size == (24, 40) and predictor.single_batch
    images = np.random.default_rng(0).random((3, 3, 24, 40), dtype=np.float32)
    # The graph is a 1 x 1 convolution of weight 0.5 per channel and a sigmoid: a batch of 3 goes frame by frame.
    expected = 1 / (1 + np.exp(-0.5 * images.sum(axis=1, keepdims=True)))
    np.testing.assert_allclose(predictor.predict(images), expected, rtol=1e-5)


def test_a_free_batch_and_a_size_from_the_metadata(tmp_path):
    free_batch = load_model(conv_model(tmp_path / "batch.onnx", ("n", 3, 32, 32)), "cpu")
    assert free_batch.input_size == (32, 32) and not free_batch.single_batch
    assert free_batch.predict(torch.rand(2, 3, 32, 32)).shape == (2, 1, 32, 32)
    # A free height and width: the size the metadata records (the size the network was trained at).
    free_size = load_model(conv_model(tmp_path / "size.onnx", (1, 3, "h", "w"), metadata={"input_size": [48, 16]}),
                           "cpu")
    assert free_size.input_size == (48, 16)
    recorded = load_model(conv_model(tmp_path / "same.onnx", metadata={"input_size": [32, 32]}), "cpu")
    assert recorded.input_size == (32, 32)


# model -> a fragment of its one message: what is wrong, and (every message) what the pipeline needs
MISFITS = {
    "channels last": (dict(input_shape=(1, 32, 32, 3), nhwc=True),
                      "its input 'input' is tensor(float) 1 x 32 x 32 x 3: channels last (N x H x W x C); "
                      "vinetrain feeds float32 N x 3 x H x W"),
    "two input channels": (dict(input_shape=(1, 2, 32, 32)), "1 x 2 x 32 x 32: 2 channels, not 3"),
    "a fixed batch of 4": (dict(input_shape=(4, 3, 32, 32)), "a batch fixed at 4"),
    "two output channels": (dict(out_channels=2), "its output 'output' is tensor(float) 1 x 2 x 32 x 32: 2 channels "
                                                  "(one per class?), not 1; vinetrain reads one float map N x 1"),
    "a smaller output": (dict(stride=2), "1 x 1 x 16 x 16: 16 x 16, not the input's 32 x 32"),
    "metadata of another size": (dict(metadata={"input_size": [64, 64]}),
                                 "1 x 3 x 32 x 32, but its vinetrain metadata records the input size 64 x 64"),
    "a damaged recorded size": (dict(metadata={"input_size": "64x64"}),
                                "its vinetrain metadata records input_size '64x64', not [height, width]"),
    "no size at all": (dict(input_shape=(1, 3, "h", "w")), "1 x 3 x h x w: no fixed height and width, and no "
                                                           "vinetrain metadata"),
}


@pytest.mark.parametrize("case", MISFITS)
def test_a_model_that_does_not_fit_is_refused_on_load(case, tmp_path):
    spec, fragment = MISFITS[case]
    path = conv_model(tmp_path / "misfit.onnx", **spec)
    with pytest.raises(VinetrainError) as refused:
        load_model(path, "cpu")
    message = str(refused.value)
    assert message.startswith(f"{path}: ") and fragment in message, message


def declared(name, kind, shape):
    return SimpleNamespace(name=name, type=kind, shape=shape)


FRAMES = declared("frames", "tensor(float)", [1, 3, 8, 8])
PROBABILITIES = declared("probabilities", "tensor(float)", [1, 1, 8, 8])


def test_check_model_on_declarations_no_small_graph_shows():
    assert check_model([FRAMES], [PROBABILITIES], {}, "m.onnx").input_size == (8, 8)
    cases = [
        ([FRAMES, declared("depth", "tensor(float)", [1, 1, 8, 8])], [PROBABILITIES],
         "m.onnx: the model has 2 inputs ('frames', 'depth'); vinetrain feeds one, float32 N x 3 x H x W"),
        ([declared("frames", "tensor(uint8)", [1, 3, 8, 8])], [PROBABILITIES],
         "tensor(uint8) 1 x 3 x 8 x 8: not float32"),
        ([declared("frames", "tensor(float)", [3, 8, 8])], [PROBABILITIES], "3 x 8 x 8: 3 dimensions, not 4"),
        ([declared("frames", "tensor(float)", [1, "c", 8, 8])], [PROBABILITIES],
         "1 x c x 8 x 8: a channel count that is not fixed at 3"),
        ([FRAMES], [PROBABILITIES, declared("aux", "tensor(float)", [1, 1, 8, 8])],
         "m.onnx: the model has 2 outputs ('probabilities', 'aux'); vinetrain reads one float map N x 1 x H x W"),
        ([FRAMES], [declared("mask", "tensor(bool)", [1, 1, 8, 8])], "tensor(bool) 1 x 1 x 8 x 8: not a float map"),
        ([FRAMES], [declared("mask", "tensor(float)", [1, None, 8, 8])], "? x 8 x 8: a channel count not fixed at 1"),
    ]
    for inputs, outputs, fragment in cases:
        with pytest.raises(VinetrainError) as refused:
            check_model(inputs, outputs, {}, "m.onnx")
        assert fragment in str(refused.value), (fragment, str(refused.value))


def test_a_file_that_is_not_what_its_suffix_says(tmp_path):
    onnx_file = conv_model(tmp_path / "m.onnx")
    torch.save({"weights": torch.zeros(2)}, tmp_path / "torch.onnx")
    (tmp_path / "notes.onnx").write_text("a model, honestly\n")
    (tmp_path / "empty.onnx").write_bytes(b"")
    (tmp_path / "random.onnx").write_bytes(bytes(range(256)))
    assert is_onnx_file(onnx_file) and not is_onnx_file(tmp_path / "torch.onnx")
    refusals = {"torch.onnx": "not an ONNX model: it is a PyTorch file; commands that take a model read "
                              "checkpoints by their .pt suffix",
                "notes.onnx": "not an ONNX model: it is a text file (starts with 'a model, honestly'), not a model",
                "empty.onnx": "not an ONNX model: the file is empty (0 bytes)",
                "random.onnx": "not an ONNX model: it is a binary file of 256 bytes that is neither a PyTorch nor "
                               "an ONNX model"}
    for name, fragment in refusals.items():
        with pytest.raises(VinetrainError) as refused:
            load_model(tmp_path / name, "cpu")
        assert str(refused.value).startswith(f"{tmp_path / name}: {fragment}"), str(refused.value)
    renamed = tmp_path / "m.pt"
    renamed.write_bytes(onnx_file.read_bytes())
    with pytest.raises(VinetrainError, match="m.pt: not a PyTorch checkpoint: it looks like an ONNX model; commands "
                                             "that take a model read ONNX files by their .onnx suffix"):
        load_model(renamed, "cpu")
    assert describe_file(renamed) == describe_file(onnx_file)
