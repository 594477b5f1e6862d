"""Test-time augmentation (`plans infer --tta mirror`, neural/tta.py): the averaged reading of a
demonstration is the averaged reading of its mirror image, mirrored back; confidences are the mean of
the two readings' probabilities; what cannot be read that way is refused."""

import numpy as np
import pytest
import torch

from plans_py.dsl.vocab import VIZDOOM
from plans_py.neural.augment import mirror_action_table, mirror_batch
from plans_py.neural.data import Shapes
from plans_py.neural.model import build_model
from plans_py.neural.tta import check_tta, decode

SHAPES = Shapes(env="vizdoom", frame=(80, 80, 3), num_actions=len(VIZDOOM.actions),
                num_perceptions=len(VIZDOOM.perceptions), max_len=5)


def model_and_demos(arch: str, seed: int = 0):
    torch.manual_seed(seed)
    model = build_model(arch, SHAPES).eval()
    # Batch norm on made-up moving statistics, so that eval mode is not the identity of a fresh model.
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.uniform_(-0.5, 0.5)
            module.running_var.uniform_(0.5, 2.0)
    frames = torch.randint(0, 256, (4, 5, 80, 80, 3)).float()
    lengths = torch.tensor([5, 3, 2, 4])
    return model, frames, lengths


def mirrored(frames: torch.Tensor) -> torch.Tensor:
    dummy = torch.zeros(frames.shape[:2], dtype=torch.long)
    return mirror_batch(np.ones(len(frames), dtype=bool), frames, dummy, dummy)[0]


@pytest.mark.parametrize("arch", ["aligned", "paired"])
def test_the_mirror_reading_is_symmetric(arch):
    model, frames, lengths = model_and_demos(arch)
    straight = decode(model, frames, lengths, "mirror")
    flipped = decode(model, mirrored(frames), lengths, "mirror")
    table = mirror_action_table(SHAPES.num_actions + 1)  # <e> maps to itself
    for i, n in enumerate(lengths.tolist()):
        assert straight.num_actions[i] == flipped.num_actions[i] == n - 1
        assert table[flipped.actions[i, : n - 1]].tolist() == straight.actions[i, : n - 1].tolist()
        assert torch.allclose(straight.action_conf[i, :n], flipped.action_conf[i, :n], atol=1e-6)
        assert torch.equal(straight.perceptions[i, :n], flipped.perceptions[i, :n])
        assert torch.allclose(straight.perception_conf[i, :n], flipped.perception_conf[i, :n], atol=1e-6)


@pytest.mark.parametrize("arch", ["aligned", "paired"])
def test_confidence_is_the_mean_of_both_readings(arch):
    model, frames, lengths = model_and_demos(arch, seed=1)
    averaged = decode(model, frames, lengths, "mirror")
    with torch.no_grad():
        _, actions, perceptions = model._logits(frames, lengths)
        _, mirror_actions, mirror_perceptions = model._logits(mirrored(frames), lengths)
    table = mirror_action_table(SHAPES.num_actions)
    for i, n in enumerate(lengths.tolist()):
        for t in range(n - 1):
            chosen = int(averaged.actions[i, t])
            mean = (actions[i, t].softmax(-1)[chosen] + mirror_actions[i, t].softmax(-1)[table[chosen]]) / 2
            assert float(averaged.action_conf[i, t]) == pytest.approx(float(mean), abs=1e-5)
            # The chosen class is the one with the largest mean probability.
            means = (actions[i, t].softmax(-1) + mirror_actions[i, t].softmax(-1)[table]) / 2
            assert chosen == int(means.argmax())
        for t in range(n):
            means = (perceptions[i, t].softmax(-1) + mirror_perceptions[i, t].softmax(-1)) / 2
            assert averaged.perceptions[i, t].tolist() == (means.argmax(-1) == 1).tolist()
            assert torch.allclose(averaged.perception_conf[i, t], means.max(-1).values, atol=1e-5)


def test_none_is_plain_decoding():
    model, frames, lengths = model_and_demos("paired")
    plain, same = model.decode(frames, lengths), decode(model, frames, lengths, "none")
    assert torch.equal(plain.actions, same.actions) and torch.equal(plain.perception_conf, same.perception_conf)


def test_what_cannot_be_read_twice_is_refused():
    check_tta("mirror", "vizdoom", "paired")
    check_tta("none", "karel", "plans")
    with pytest.raises(ValueError, match="is for vizdoom frames; this dataset is karel"):
        check_tta("mirror", "karel", "aligned")
    with pytest.raises(ValueError, match="frame-aligned network"):
        check_tta("mirror", "vizdoom", "plans")
    with pytest.raises(ValueError, match="expected one of none, mirror"):
        check_tta("flip", "vizdoom", "aligned")


@pytest.mark.parametrize("line, flags, key, value, refused", [
    ('tta = "mirror"', ("--tta", "mirror"), "[infer] tta", "mirror",
     r"\[infer\] tta: tta 'mirror' needs a frame-aligned"),
    ("calibrate = true", ("--calibrate",), "[infer] calibrate", True,
     r"\[infer\] calibrate: temperatures are fitted for a frame-aligned"),
], ids=["tta", "calibrate"])
def test_reproduce_passes_a_reading_option_to_the_network_stages_only(tmp_path, line, flags, key, value, refused):
    """[infer] tta and calibrate change how the network reads the demos: they reach the network's infer
    stages (and the solves of their specs) as flags and recorded settings, never the oracle's."""
    from plans_py.reproduce.config import ConfigError, load_config
    from plans_py.reproduce.stages import stages

    text = (
        '[experiment]\nenv = "vizdoom"\nseeds = [0]\n[dataset]\nenv = "vizdoom"\nnum_train = 4\nnum_test = 2\n'
        f'num_val = 2\n[train]\narch = "paired"\nsteps = 2\n[infer]\nk = [25]\n{line}\n[solve]\n'
        'filters = ["none"]\n'
    )
    path = tmp_path / "reading.toml"
    path.write_text(text)
    listed = {s.name: s for s in stages(load_config(path), tmp_path / "run")}
    network = listed["infer seed 0 k=25"]
    assert network.command[-2 - len(flags):-2] == flags and network.settings[key] == value
    assert flags[0] not in listed["infer oracle k=25"].command
    assert listed["solve seed_0_k25_none"].settings[key] == value
    # Without the key, the settings are those of runs made before it existed.
    path.write_text(text.replace(f"{line}\n", ""))
    untouched = {s.name: s for s in stages(load_config(path), tmp_path / "run")}["infer seed 0 k=25"]
    assert key not in untouched.settings and flags[0] not in untouched.command
    path.write_text(text.replace('arch = "paired"', 'arch = "plans"'))
    with pytest.raises(ConfigError, match=refused):
        load_config(path)
    path.write_text(text.replace(line, line.split(" = ")[0] + ' = "yes"'))
    with pytest.raises(ConfigError, match=line.split(" = ")[0]):
        load_config(path)
