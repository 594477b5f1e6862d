"""`plans reproduce --workers N`: engine processes for a ViZDoom dataset, never part of a stage's settings
(the dataset is the same for any number), and never applied to Karel (its generator is one sequential,
bit-exact stream)."""

from pathlib import Path

from plans_py.reproduce.config import load_config
from plans_py.reproduce.stages import stages

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def generate_stage(config, run_dir: Path, workers: int):
    return next(s for s in stages(config, run_dir, generate_workers=workers) if s.name == "generate")


def test_vizdoom_generation_gets_the_workers_and_keeps_its_settings(tmp_path):
    config = load_config(CONFIGS / "vizdoom-quick.toml")
    one, two = generate_stage(config, tmp_path, 1), generate_stage(config, tmp_path, 2)
    assert "--workers" not in one.command
    assert two.command[-2:] == ("--workers", "2")
    assert one.settings == two.settings  # a run generated with 2 workers resumes with 1, and back


def test_karel_generation_stays_sequential(tmp_path):
    config = load_config(CONFIGS / "karel-quick.toml")
    assert "--workers" not in generate_stage(config, tmp_path, 4).command
