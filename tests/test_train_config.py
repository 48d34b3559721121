"""TrainConfig: the shipped TOML files, round trip, overrides, and one-line errors for bad fields and types."""

from pathlib import Path

import pytest

from model.augment import AugmentConfig
from model.config import EfficientPPSConfig
from model.train_config import TrainConfig, config_from_dict, load_config, parse_override
from monitorgen.errors import MonitorgenError

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def test_default_toml_is_the_embedded_default():
    assert load_config(CONFIGS / "default.toml") == TrainConfig()
    assert load_config(None) == TrainConfig()
    assert TrainConfig().model.input_size == 480


def test_full_toml_is_the_paper_resolution():
    c = load_config(CONFIGS / "full.toml")
    assert c.model.input_size == 480 and c.amp and c.model.pretrained
    assert c.model == EfficientPPSConfig(input_size=480)  # the network is the default one, at 480 px


def test_round_trip_through_toml_and_dict(tmp_path):
    c = load_config(None, ["epochs=3", "max_steps=7", "model.fpn_channels=32", "augment.scale=[0.9, 1.1]",
                           "model.loss_weights=[['loss_mask', 2.0]]", "grad_clip_norm=none"])
    assert c.epochs == 3 and c.max_steps == 7 and c.model.fpn_channels == 32 and c.augment.scale == (0.9, 1.1)
    assert c.model.loss_weights == (("loss_mask", 2.0),) and c.grad_clip_norm is None
    path = tmp_path / "c.toml"
    path.write_text(c.to_toml())
    assert load_config(path) == c
    assert config_from_dict(c.to_dict()) == c


def test_a_file_sets_only_what_it_names(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("epochs = 2\nlr = 1\n[augment]\nenabled = false\n")
    c = load_config(path)
    assert c.epochs == 2 and c.lr == 1.0 and isinstance(c.lr, float)
    assert c.augment == AugmentConfig(enabled=False) and c.model == TrainConfig().model


def test_override_parsing():
    assert parse_override("model.input_size=64") == (["model", "input_size"], 64)
    assert parse_override("device=cpu") == (["device"], "cpu")  # a bare word is a string
    assert parse_override("amp=false") == (["amp"], False)


@pytest.mark.parametrize("text, words", [
    ("epoch = 2", ["unknown config field", "'epoch'", "epochs"]),
    ("[model]\nfpn = 3", ["unknown config field", "'model.fpn'", "fpn_channels"]),
    ("[augmentation]\nenabled = false", ["unknown config field", "'augmentation'"]),
    ("epochs = \"ten\"", ["epochs", "expected an integer"]),
    ("lr = true", ["lr", "expected a number"]),
    ("amp = 1", ["amp", "expected true or false"]),
    ("[model]\ninput_size = 1.5", ["model.input_size", "expected an integer"]),
    ("[augment]\nscale = [1.0]", ["augment.scale", "2 values"]),
    ("model = 3", ["model", "expected a table"]),
    ("[model]\nnorm = \"layer\"", ["norm must be one of"]),
    ("batch_size = 0", ["batch_size must be >= 1"]),
    ("[augment]\nflip_vertical = 2.0", ["probability"]),
    ("epochs = ", ["not valid TOML"]),
])
def test_bad_config_is_one_line_error(tmp_path, text, words):
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n")
    with pytest.raises(MonitorgenError) as e:
        load_config(path)
    message = str(e.value)
    assert "\n" not in message and str(path) in message
    for w in words:
        assert w in message


def test_missing_file_and_bad_override():
    with pytest.raises(MonitorgenError, match="config file not found"):
        load_config("/no/such/config.toml")
    with pytest.raises(MonitorgenError, match="KEY=VALUE"):
        load_config(None, ["epochs"])
    with pytest.raises(MonitorgenError, match="'model.nope'"):
        load_config(None, ["model.nope=1"])
