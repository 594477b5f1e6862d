"""Temperature scaling fitted on val (`plans infer --calibrate`, neural/calibrate.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from plans_py.cli import cli
from plans_py.formats.specs import Specs
from plans_py.neural.calibrate import LOG_T_RANGE, Temperatures, fit_temperature, nll
from plans_py.neural.infer import infer_specs
from plans_py.neural.train import TrainConfig, train


def sampled(temperature_of_the_logits: float, n: int = 20000, classes: int = 5, seed: int = 0):
    """Tokens drawn from softmax(z), and logits that are z scaled by `temperature_of_the_logits`."""
    generator = torch.Generator().manual_seed(seed)
    z = torch.randn(n, classes, generator=generator) * 2
    targets = torch.multinomial(torch.softmax(z, -1), 1, generator=generator).squeeze(1)
    return z * temperature_of_the_logits, targets


@pytest.mark.parametrize("scale", [0.5, 1.0, 3.0])
def test_the_fitted_temperature_undoes_an_over_or_underconfident_scale(scale):
    logits, targets = sampled(scale)
    assert fit_temperature(logits, targets) == pytest.approx(scale, rel=0.05)


def test_the_fit_is_the_minimum_of_the_nll_within_its_range():
    logits, targets = sampled(2.0, n=3000)
    best = fit_temperature(logits, targets)
    assert math.log(best) > LOG_T_RANGE[0] and math.log(best) < LOG_T_RANGE[1]
    for other in (best * 0.9, best * 1.1):
        assert nll(logits, targets, best) < nll(logits, targets, other)
    assert fit_temperature(logits[:0], targets[:0]) == 1.0


@pytest.fixture(scope="module")
def aligned_run(tiny_dataset, tmp_path_factory):
    run = tmp_path_factory.mktemp("calibrate") / "run"
    train(tiny_dataset, run, TrainConfig(arch="aligned", steps=4, batch_size=4, k=4, eval_every=4, log_every=4,
                                         eval_programs=4))
    return run


def test_calibrated_specs_keep_every_token_and_move_the_confidences(tiny_dataset, aligned_run, tmp_path):
    plain = infer_specs(tiny_dataset, aligned_run, tmp_path / "plain.h5", k=4)
    fitted = infer_specs(tiny_dataset, aligned_run, tmp_path / "fitted.h5", k=4, calibrate=True)
    assert "temperatures" not in plain and set(fitted["temperatures"]) == {"action", "perception"}
    assert fitted["exact_demo_fraction"] == plain["exact_demo_fraction"]
    moved = 0
    with Specs(tmp_path / "plain.h5") as a, Specs(tmp_path / "fitted.h5") as b:
        for program_id in a.ids:
            for x, y in zip(a[program_id].demos, b[program_id].demos, strict=True):
                assert x.actions == y.actions and np.array_equal(x.perceptions, y.perceptions)
                moved += not np.allclose(x.perception_conf, y.perception_conf)
    assert moved > 0


def test_unit_temperatures_decode_exactly_as_without(tiny_dataset, aligned_run):
    from plans_py.neural.checkpoint import load_checkpoint
    from plans_py.neural.data import load_split
    from plans_py.neural.infer import model_from_checkpoint
    from plans_py.neural.train import to_device
    from plans_py.neural.tta import decode

    state = load_checkpoint(aligned_run)
    model = model_from_checkpoint(aligned_run / "checkpoint.pt", state, torch.device("cpu"))
    frames, lengths, _, _ = to_device(load_split(tiny_dataset, "val", k=4), np.arange(3), torch.device("cpu"))
    plain, unit = decode(model, frames, lengths), decode(model, frames, lengths, temperatures=Temperatures())
    assert torch.equal(plain.actions, unit.actions) and torch.allclose(plain.perception_conf, unit.perception_conf)


def test_calibrate_is_refused_for_oracle_specs(tiny_dataset, tmp_path):
    result = CliRunner().invoke(cli, ["infer", str(tiny_dataset), "--oracle", "--calibrate", "--out",
                                      str(tmp_path / "o.h5")])
    assert result.exit_code == 2 and "--calibrate is for a network's specs only" in result.output
