import urllib.error

import pytest
import torch
import torch.nn.functional as F
import torchvision
from typer.testing import CliRunner

from vinetrain.cli import app
from vinetrain.core import paper
from vinetrain.core.errors import VinetrainError
from vinetrain.model import MODEL_NAMES
from vinetrain.model.info import count_macs, count_parameters
from vinetrain.model.paper import pool_geometry
from vinetrain.model.pretrained import init_weights
from vinetrain.model.registry import MODELS, WithSigmoid, build_model


def test_paper_model_has_the_papers_parameter_count_and_macs():
    model = build_model("paper")
    assert count_parameters(model) == 1_042_010 == paper.PARAMETERS
    assert round(count_macs(model, 224, 224) / 1e6) == 184


def test_layers_after_the_high_tap_are_removed():
    features = build_model("paper").backbone.features
    assert len(features) == 14
    assert len(features[13].block) == 1  # only the expansion conv of block 13
    assert features[13].block[0].out_channels == 672


@pytest.mark.parametrize(("height", "width", "low", "high"), [(224, 224, (28, 28), (14, 14)),
                                                               (240, 320, (30, 40), (15, 20))])
def test_paper_model_shapes(height, width, low, high):
    model = build_model("paper").eval()
    x = torch.rand(2, 3, height, width)
    with torch.no_grad():
        low_f, high_f = model.backbone(x)
        out = model(x)
    assert low_f.shape == (2, 240, *low)
    assert high_f.shape == (2, 672, *high)
    assert out.shape == (2, 1, height, width)
    probabilities = WithSigmoid(model)(x)
    assert probabilities.min() >= 0 and probabilities.max() <= 1


def test_fine_variant_adds_a_1x1_classifier_on_the_quarter_resolution_expansion():
    torch.manual_seed(0)
    model = build_model("paper-fine").eval()
    # One 72 -> 1 conv with its bias on top of the paper's network, and nothing else.
    assert count_parameters(model) == paper.PARAMETERS + 72 + 1
    x = torch.rand(2, 3, 64, 96)
    captured = {}
    features = model.backbone.features
    for name, layer in (("fine", features[4].block[0]), ("low", features[7].block[0]), ("high", features[13])):
        layer.register_forward_hook(lambda _module, _input, output, name=name: captured.__setitem__(name, output))
    head = model.head
    with torch.no_grad():
        out = model(x)
        assert captured["fine"].shape == (2, 72, 16, 24)
        # The head by hand from the taps torchvision's own layers produced: the paper's sum at 1/8, then x2 to
        # 1/4 plus the fine branch, then x4 to the input.
        kernel, stride = pool_geometry(4, 6)
        gate = F.interpolate(torch.sigmoid(head.scale(F.avg_pool2d(captured["high"], kernel, stride))), (4, 6),
                             mode="bilinear", align_corners=False)
        coarse = head.high_classifier(head.cbr(captured["high"]) * gate)
        eighth = F.interpolate(coarse, (8, 12), mode="bilinear") + head.low_classifier(captured["low"])
        quarter = F.interpolate(eighth, (16, 24), mode="bilinear") + head.fine_classifier(captured["fine"])
        expected = F.interpolate(quarter, (64, 96), mode="bilinear")
    torch.testing.assert_close(out, expected)
    assert not torch.allclose(out, F.interpolate(eighth, (64, 96), mode="bilinear"), atol=1e-3)


def test_pool_geometry_is_the_papers_at_224_and_scales_with_the_map():
    assert pool_geometry(14, 14) == ((12, 12), (4, 5))
    # 320x240 input: 15x20 map; kernel 12*15/14 = 12.9 -> 13, 12*20/14 = 17.1 -> 17; strides 4.3 -> 4, 7.1 -> 7
    assert pool_geometry(15, 20) == ((13, 17), (4, 7))
    assert pool_geometry(2, 2) == ((2, 2), (1, 1))


def test_lraspp_reference_outputs_one_channel_at_input_size():
    model = build_model("lraspp").eval()
    with torch.no_grad():
        assert model(torch.rand(1, 3, 64, 64)).shape == (1, 1, 64, 64)


def test_every_name_has_a_network():
    assert tuple(MODELS) == MODEL_NAMES


def test_unknown_model_name():
    with pytest.raises(VinetrainError, match="unknown model 'unet'.*paper"):
        build_model("unet")


def test_info_command_prints_parameters_macs_and_taps():
    result = CliRunner().invoke(app, ["info", "paper"])
    assert result.exit_code == 0, result.output
    assert "1,042,010" in result.output
    assert "184.0 M" in result.output  # PAPER.md: 184 M (classifying before the x2 upsampling saves 75 k)
    assert "features[7].block[0]" in result.output and "features[13].block[0]" in result.output


@pytest.mark.parametrize("name", list(MODELS))
def test_pretrained_file_loads_into_the_backbone(tmp_path, name):
    torch.manual_seed(1)
    source = torchvision.models.mobilenet_v3_large(weights=None).state_dict()
    path = tmp_path / "mnv3.pth"
    torch.save(source, path)
    model = build_model(name)
    report = init_weights(model, name, str(path))
    own = model.state_dict()
    prefix = model.backbone_state_prefix()
    backbone_keys = [k for k in own if k.startswith(prefix)]
    assert report.loaded == len(backbone_keys) and not report.missing and not report.mismatched
    assert report.unused == len(source) - len(backbone_keys)
    for key in backbone_keys:
        assert torch.equal(own[key], source["features." + key[len(prefix):]])


def test_pretrained_file_reports_shape_mismatches(tmp_path):
    source = torchvision.models.mobilenet_v3_large(weights=None).state_dict()
    source["features.0.0.weight"] = torch.zeros(16, 1, 3, 3)
    torch.save(source, tmp_path / "bad.pth")
    report = init_weights(build_model("paper"), "paper", str(tmp_path / "bad.pth"))
    assert report.mismatched == ["0.0.weight (16, 1, 3, 3) vs (16, 3, 3, 3)"]
    assert "1 shape mismatches" in report.summary()


def test_pretrained_file_of_another_network_is_refused(tmp_path):
    torch.save(torch.nn.Linear(3, 2).state_dict(), tmp_path / "linear.pth")
    with pytest.raises(VinetrainError, match="no tensor matches"):
        init_weights(build_model("paper"), "paper", str(tmp_path / "linear.pth"))
    with pytest.raises(VinetrainError, match="file not found"):
        init_weights(build_model("paper"), "paper", str(tmp_path / "missing.pth"))


def test_imagenet_offline_explains_how_to_pass_a_file(monkeypatch):
    def offline(*args, **kwargs):
        raise urllib.error.URLError("no network")

    monkeypatch.setattr(torchvision.models._api, "load_state_dict_from_url", offline)
    with pytest.raises(VinetrainError, match="--pretrained PATH"):
        init_weights(build_model("paper"), "paper", "imagenet")
