"""ViZDoom: the room we build, the engine set-up, perceptions, determinism, generator and dataset files.

Tests that need the engine skip, printing the reason, where `vizdoom` is missing or does not start.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from plans_py.data.defaults import VizdoomDatasetConfig
from plans_py.dsl.vocab import VIZDOOM
from plans_py.envs import environment
from plans_py.envs.vizdoom import (
    ATTACK_HOLD,
    DoomInit,
    Label,
    downsize,
    engine_problem,
    perceive,
    sample_init,
)
from plans_py.envs.vizdoom_map import build_behavior, build_wad

A = VIZDOOM.action_index
P = VIZDOOM.perception_index

_PROBLEM: list[str | None] = []


def _engine_problem() -> str | None:
    if not _PROBLEM:
        _PROBLEM.append(engine_problem())
    return _PROBLEM[0]


@pytest.fixture(scope="module")
def game():
    problem = _engine_problem()
    if problem is not None:
        print(f"ViZDoom engine unavailable: {problem}")
        pytest.skip(f"ViZDoom engine unavailable: {problem}")
    from plans_py.envs.vizdoom import DoomGame

    with DoomGame() as instance:
        yield instance


# -- without the engine --------------------------------------------------------------------------------


def _lumps(wad: bytes) -> list[tuple[str, bytes]]:
    kind, count, offset = struct.unpack_from("<4sii", wad)
    assert kind == b"PWAD"
    lumps = []
    for i in range(count):
        start, size, name = struct.unpack_from("<ii8s", wad, offset + 16 * i)
        lumps.append((name.rstrip(b"\0").decode(), wad[start : start + size]))
    return lumps


def test_wad_has_the_map_lumps_and_is_reproducible():
    wad = build_wad()
    assert wad == build_wad()
    lumps = dict(_lumps(wad))
    assert [name for name, _ in _lumps(wad)] == ["MAP01", "TEXTMAP", "BEHAVIOR", "ENDMAP", "DECORATE", "ZMAPINFO"]
    textmap = lumps["TEXTMAP"].decode()
    assert 'namespace = "zdoom";' in textmap and "heightceiling = 104" in textmap and "lightlevel = 210" in textmap
    assert textmap.count("linedef") == 7 and "x = -480.0; y = 288.0" in textmap
    assert "actor MyPlayer : DoomPlayer" in lumps["DECORATE"].decode()


def test_behavior_directory_lists_the_original_script_numbers():
    behavior = build_behavior()
    assert behavior[:4] == b"ACS\0"
    (directory,) = struct.unpack_from("<i", behavior, 4)
    (count,) = struct.unpack_from("<i", behavior, directory)
    entries = [struct.unpack_from("<iii", behavior, directory + 4 + 12 * i) for i in range(count)]
    numbers = sorted(number % 1000 for number, _, _ in entries)
    assert numbers == sorted([1, 20, *range(5, 10), *range(10, 15), *range(15, 20), *range(21, 26)])
    assert [number // 1000 for number, _, _ in entries].count(4) == 1  # one ENTER script
    assert all(args == 2 for number, _, args in entries if number % 1000 != 1)


def test_downsize_averages_areas():
    rng = np.random.default_rng(0)
    screen = rng.integers(0, 256, (120, 160, 3)).astype(np.uint8)
    frame = downsize(screen)
    assert frame.shape == (80, 80, 3) and frame.dtype == np.uint8
    f = screen.astype(np.float64)
    # Output row 0 = (row 0 + row 1 / 2) / 1.5, averaged over column pairs.
    expected = ((f[0, 0::2] + f[0, 1::2]) / 2 + (f[1, 0::2] + f[1, 1::2]) / 4) / 1.5
    assert np.abs(frame[0].astype(float) - expected).max() <= 0.5
    assert (downsize(np.full((120, 160, 3), 77, np.uint8)) == 77).all()


def test_perceive_uses_names_and_the_screen_centre():
    labels = [Label("Demon", 70, 40, 20, 30), Label("DeadHellKnight", 60, 50, 40, 20), Label("Revenant", 0, 0, 80, 60)]
    there_d, there_h, there_r, target_d, target_h, target_r = perceive(labels)
    assert (there_d, there_h, there_r) == (True, False, True)
    assert (target_d, target_h, target_r) == (True, False, False)  # centre (80, 60) must be strictly inside


def test_sampler_draws_as_documented():
    rng = np.random.RandomState(123)
    for _ in range(50):
        init = sample_init(rng)
        groups = init.groups()
        positions = [p for group in groups for p in group]
        assert len(set(positions)) == len(positions)
        assert all(len(group) in (4, 5) for group in groups[1:])
        assert all(-480 <= x < 64 and 64 <= y < 480 for x, y in positions)


coords = st.tuples(st.integers(-480, 63), st.integers(64, 479))


@given(st.lists(coords, min_size=1, max_size=1), *(st.lists(coords, max_size=5) for _ in range(4)))
def test_init_positions_round_trip(player, demons, hellknights, revenants, ammo):
    init = DoomInit(player[0], tuple(demons), tuple(hellknights), tuple(revenants), tuple(ammo))
    positions, lengths = init.to_arrays(5)
    assert DoomInit.from_arrays(positions, lengths) == init


def test_vocabulary_matches_the_benchmark():
    assert VIZDOOM.num_tokens == 42 and VIZDOOM.tokens[27] == "MOVE_FORWARD" and VIZDOOM.tokens[41] == "MyAmmo"
    assert VIZDOOM.tokens[12:17] == ("R=2", "R=3", "R=4", "R=5", "R=6")
    assert VIZDOOM.actions[6] == "ATTACK" and "SELECT_WEAPON2" not in VIZDOOM.actions


# -- with the engine -----------------------------------------------------------------------------------

# The player at (-400, 400) faces the room centre's quadrant diagonal: 315 degrees (south-east).
PLAYER = (-400, 400)
AHEAD = (-294, 294)  # 150 units straight ahead
BEHIND = (-470, 470)  # 100 units straight behind


def test_player_faces_the_diagonal_towards_the_centre(game):
    import vizdoom

    game.reset(DoomInit(PLAYER))
    assert game.game.get_game_variable(vizdoom.GameVariable.ANGLE) == pytest.approx(315, abs=0.01)
    assert game.selected_weapon() == 2  # pistol


def test_known_scene_perceptions(game):
    init = DoomInit(PLAYER, demons=(AHEAD,), hellknights=(BEHIND,))
    first = game.reset(init)
    assert first.perceptions[P["ISTHERE Demon"]] and first.perceptions[P["INTARGET Demon"]]
    assert not first.perceptions[P["ISTHERE HellKnight"]]  # behind the player: not drawn
    assert not first.perceptions[P["ISTHERE Revenant"]]
    assert first.count("Demon") == 1 and first.count("HellKnight") == 1
    shot = game.step(A["ATTACK"])  # captured right after the shot (docs/vizdoom.md, "Environment facts")
    assert not shot.perceptions[P["ISTHERE Demon"]] and not shot.perceptions[P["INTARGET Demon"]]
    assert any(label.name == "DeadDemon" for label in shot.labels)
    turned = game.step(A["TURN_LEFT"])
    assert not any(turned.perceptions)


def test_spawns_are_tested_against_the_player_start_spot(game):
    # The original's `vizdoom_env/vizdoom_env.py` spawns monsters before it teleports the player, so (-470, 300),
    # next to the start spot, is blocked (docs/vizdoom.md, "The map is ours").
    first = game.reset(DoomInit((-100, 300), demons=((-470, 300), (-200, 200))))
    assert first.count("Demon") == 1


def test_attack_timing_depends_on_the_weapon():
    assert ATTACK_HOLD[2] == 5 and ATTACK_HOLD[5] == 9


def _demo_hash(game, init: DoomInit, actions: list[int]) -> str:
    from plans_py.envs.vizdoom import rollout

    return hashlib.sha256(rollout(game, init, actions).frames.tobytes()).hexdigest()


SCENE = DoomInit((-300, 200), demons=((-100, 300), (0, 400)), hellknights=((-200, 450),), revenants=((-50, 150),))
ACTIONS = [A["ATTACK"], A["TURN_LEFT"], A["ATTACK"], A["MOVE_FORWARD"], A["TURN_RIGHT"], A["ATTACK"]]


def test_frames_are_identical_within_a_process(game):
    first = _demo_hash(game, SCENE, ACTIONS)
    game.reset(DoomInit((0, 100), demons=((-300, 300),)))
    game.step(A["ATTACK"])
    assert _demo_hash(game, SCENE, ACTIONS) == first


def test_frames_are_identical_across_processes(game):
    code = (
        "import hashlib, json, sys\n"
        "from plans_py.envs.vizdoom import DoomGame, DoomInit, rollout\n"
        "init, actions = json.loads(sys.argv[1])\n"
        "init = DoomInit(tuple(init[0]), *(tuple(map(tuple, g)) for g in init[1:]))\n"
        "with DoomGame() as game:\n"
        "    print(hashlib.sha256(rollout(game, init, actions).frames.tobytes()).hexdigest())\n"
    )
    argument = json.dumps([[list(SCENE.player), *[list(map(list, g)) for g in SCENE.groups()[1:]]], ACTIONS])
    src = str(Path(__file__).resolve().parents[1] / "src")
    out = subprocess.run(
        [sys.executable, "-c", code, argument], capture_output=True, text=True, check=True,
        env={"PYTHONPATH": src, "PATH": "/usr/bin:/bin", "HOME": str(Path.home())},
    )
    assert out.stdout.strip() == _demo_hash(game, SCENE, ACTIONS)


# -- generator and dataset files -----------------------------------------------------------------------

SMALL = dict(num_demo_per_program=6, num_test_demo_per_program=3)


@pytest.fixture(scope="module")
def small_dataset(game, tmp_path_factory):
    from plans_py.data.vizdoom_dataset import generate_dataset

    out = tmp_path_factory.mktemp("vizdoom") / "ds"
    config = VizdoomDatasetConfig.for_variant("main", num_train=8, num_test=3, num_val=1, seed=7, **SMALL)
    generate_dataset(out, config, workers=1)
    yield out, config
    shutil.rmtree(out, ignore_errors=True)


def test_dataset_layout_and_stats(small_dataset):
    from plans_py.data.dataset import Dataset

    out, config = small_dataset
    with Dataset(out) as dataset:
        assert dataset.env == "vizdoom" and len(dataset.ids) == 12
        assert dataset.info["perception_type"] == "simple" and dataset.info["num_program_tokens"] == 42
        assert dataset.info["percepts"] == list(VIZDOOM.perception_names)
        record = dataset.record(dataset.ids[0])
        group = dataset.file[dataset.ids[0]]
        assert group["s_h"].dtype == np.uint8 and group["s_h"].compression == "gzip"
        assert record.seen.states.shape[0] == 6 and record.seen.states.shape[2:] == (80, 80, 3)
        assert record.extra["vizdoom_init_pos"].shape[:2] == (6, 5)
        assert record.extra["test_vizdoom_init_pos"].shape[:2] == (3, 5)
        assert all(1 <= len(record.seen.demo_actions(i)) <= 7 for i in range(6))
    stats = json.loads((out / "stats.json").read_text())
    assert stats["programs"] == 12 and 0 < stats["spawn_success_rate"]["Demon"] <= 1


def test_replaying_a_stored_demo_reproduces_its_frames(game, small_dataset):
    from plans_py.data.dataset import Dataset
    from plans_py.dsl.semantics import consistent
    from plans_py.dsl.syntax import parse
    from plans_py.envs.vizdoom import rollout

    out, _ = small_dataset
    with Dataset(out) as dataset:
        for program_id in dataset.ids[:3]:
            record = dataset.record(program_id)
            program = parse(record.program.tolist(), VIZDOOM)
            for prefix, demos in (("", record.seen), ("test_", record.unseen)):
                positions = record.extra[f"{prefix}vizdoom_init_pos"]
                lengths = record.extra[f"{prefix}vizdoom_init_pos_len"]
                for i in range(len(demos)):
                    init = DoomInit.from_arrays(positions[i], lengths[i])
                    actions = demos.demo_actions(i)
                    replayed = rollout(game, init, actions)
                    assert np.array_equal(replayed.frames, demos.states[i, : len(actions) + 1])
                    assert np.array_equal(replayed.perceptions, demos.perceptions[i, : len(actions) + 1])
                    assert consistent(program, VIZDOOM, actions, demos.demo_perceptions(i))


def test_original_int16_frames_still_read(small_dataset, tmp_path):
    from plans_py.data.dataset import Dataset

    out, _ = small_dataset
    copy = tmp_path / "int16"
    shutil.copytree(out, copy)
    with h5py.File(copy / "data.hdf5", "a") as file:
        for program_id in (copy / "id.txt").read_text().split():
            for field in ("s_h", "test_s_h"):
                frames = file[program_id][field][()].astype(np.int16)
                del file[program_id][field]
                file[program_id].create_dataset(field, data=frames)
    with Dataset(copy) as original, Dataset(out) as ours:
        first = original.ids[0]
        assert original.record(first).seen.states.dtype == np.int16
        assert np.array_equal(original.record(first).seen.states, ours.record(first).seen.states)
        image = environment("vizdoom").render_observation(original.record(first).seen.states[0, 0])
        assert image.size == (160, 160)


def test_resumed_and_parallel_runs_give_the_same_dataset(game, small_dataset, tmp_path):
    from plans_py.data.dataset import Dataset
    from plans_py.data.vizdoom_dataset import PARTIAL_DIR, _settings, make_shard, shard_name
    from plans_py.runtime.files import write_json_atomic

    out, config = small_dataset
    resumed = tmp_path / "resumed"
    (resumed / PARTIAL_DIR).mkdir(parents=True)
    write_json_atomic(resumed / PARTIAL_DIR / "settings.json", _settings(config))
    make_shard(config, 1, resumed / PARTIAL_DIR / shard_name(1))  # as if interrupted after shard 1
    from plans_py.data.vizdoom_dataset import generate_dataset

    generate_dataset(resumed, config, workers=2)
    with Dataset(out) as a, Dataset(resumed) as b:
        assert a.ids == b.ids
        for program_id in a.ids:
            ra, rb = a.record(program_id), b.record(program_id)
            assert np.array_equal(ra.program, rb.program)
            assert np.array_equal(ra.seen.states, rb.seen.states)
            assert np.array_equal(ra.unseen.actions, rb.unseen.actions)
    other = dataclasses.replace(config, max_demo_length=5)
    with pytest.raises(ValueError, match="other settings"):
        generate_dataset(resumed, other)


def test_a_locked_split_drops_the_excluded_program_strings_at_the_merge(game, small_dataset, tmp_path):
    """The same seed draws the reference's own programs first: every one of them is dropped as excluded,
    and the shards go on until the locked split is full of other programs."""
    from plans_py.data.dataset import Dataset
    from plans_py.data.exclusion import excluded_programs
    from plans_py.data.vizdoom_dataset import generate_dataset
    from plans_py.identity import dataset_identity

    out, config = small_dataset
    locked = dataclasses.replace(config, num_train=0, num_test=4, num_val=0)
    exclude = excluded_programs(out, ("train", "test", "val"), "vizdoom", dataset_identity(out))
    generate_dataset(tmp_path / "locked", locked, workers=2, exclude=exclude)

    def strings(directory):
        with Dataset(directory) as dataset:
            return [" ".join(dataset.vocab.tokens[i] for i in dataset.program_tokens(p)) for p in dataset.ids]

    assert len(strings(tmp_path / "locked")) == 4 and not set(strings(tmp_path / "locked")) & set(strings(out))
    stats = json.loads((tmp_path / "locked" / "stats.json").read_text())
    assert stats["dropped_excluded_program_strings"] >= 12
    recorded = json.loads((tmp_path / "locked" / "generation.json").read_text())["exclude"]
    assert recorded["programs"] == len(set(strings(out))) and recorded["identity"] == dataset_identity(out)


def test_cli_generates_the_ifelse_dataset_and_shows_it(game, tmp_path):
    from click.testing import CliRunner

    from plans_py.cli import cli

    out = tmp_path / "ifelse"
    runner = CliRunner()
    result = runner.invoke(
        cli, ["generate", "vizdoom-ifelse", str(out), "--num-train", "3", "--num-test", "1", "--num-val", "1"],
        catch_exceptions=False,
    )
    assert result.exit_code == 0, result.output
    stats = json.loads((out / "stats.json").read_text())
    assert stats["seen_demo_states"]["histogram"] == {"2": 200}
    assert set(stats["top_level_statement_kinds"]) == {"ifelse"}
    png = tmp_path / "demo.png"
    result = runner.invoke(cli, ["show", str(out), "0", "--out", str(png)], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    assert "IFELSE" in result.output and png.exists()


def test_networks_train_on_vizdoom_frames_in_memory_and_read_per_batch(small_dataset, tmp_path, monkeypatch):
    """Sizes come from the dataset (80x80x3 uint8 frames, 5-layer CNN); the per-batch reader that the
    paper-scale ViZDoom sets need gives the same weights as the in-memory split."""
    import torch

    from plans_py.neural.checkpoint import load_checkpoint
    from plans_py.neural.data import load_split
    from plans_py.neural.train import TrainConfig, TrainConfigError, train

    out, _ = small_dataset
    split = load_split(out, "train", k=3)
    assert split.shapes.env == "vizdoom" and split.shapes.frame == (80, 80, 3)
    for arch, augment in (("aligned", "none"), ("plans", "none"), ("paired", "mirror")):
        config = TrainConfig(arch=arch, steps=3, batch_size=2, k=3, checkpoint_every=3, log_every=3,
                             eval_every=3, eval_programs=1, seed=0, augment=augment)
        train(out, tmp_path / f"{arch}-memory", config)
        monkeypatch.setattr("plans_py.neural.data.IN_MEMORY_FRAMES_LIMIT", 1000)
        train(out, tmp_path / f"{arch}-lazy", config)
        monkeypatch.undo()
        a, b = load_checkpoint(tmp_path / f"{arch}-memory"), load_checkpoint(tmp_path / f"{arch}-lazy")
        for name, tensor in a["model"].items():
            assert torch.equal(tensor, b["model"][name]), (arch, name)
    with pytest.raises(TrainConfigError, match="'dihedral' is for karel frames; this dataset is vizdoom"):
        train(out, tmp_path / "augmented", config.replace(augment="dihedral"))


def test_label_pixels_and_box_margins_say_what_the_perceptions_say(game, small_dataset):
    """ISTHERE m is true exactly when m has drawn pixels, INTARGET m exactly when a box margin is positive."""
    from plans_py.data.dataset import Dataset
    from plans_py.envs.vizdoom_visibility import visibility

    first = game.reset(DoomInit(PLAYER, demons=(AHEAD,), hellknights=(BEHIND,)))
    ahead = visibility(first.labels)
    assert ahead.pixels[0] > 0 and ahead.margins[0] > 0 and ahead.pixels[1] == 0 and ahead.margins[1] is None
    out, _ = small_dataset
    states = 0
    with Dataset(out) as dataset:
        for program_id in dataset.ids[:4]:
            record = dataset.record(program_id)
            positions, lengths = record.extra["vizdoom_init_pos"], record.extra["vizdoom_init_pos_len"]
            for i in range(len(record.seen)):
                init = DoomInit.from_arrays(positions[i], lengths[i])
                observations = [game.reset(init)] + [game.step(a) for a in record.seen.demo_actions(i)]
                for observation in observations:
                    seen = visibility(observation.labels)
                    there = tuple(p > 0 for p in seen.pixels)
                    target = tuple(m is not None and m > 0 for m in seen.margins)
                    assert there + target == observation.perceptions
                    states += 1
    assert states > 20


def test_the_ceiling_benchmark_counts_every_token_and_finds_no_error_in_oracle_specs(game, small_dataset, tmp_path):
    import importlib
    import sys

    from click.testing import CliRunner

    from plans_py.cli import cli

    out, _ = small_dataset
    specs = tmp_path / "oracle.h5"
    result = CliRunner().invoke(cli, ["infer", str(out), "--oracle", "--split", "train", "--out", str(specs)])
    assert result.exit_code == 0, result.output
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    try:
        ceiling = importlib.import_module("vizdoom_ceiling")
        figures = tmp_path / "ceiling.json"
        with pytest.raises(SystemExit, match="is not in the val split"):
            ceiling.main([str(out), "--split", "val", "--k", "6", "--specs", f"oracle={specs}"])
        ceiling.main([str(out), "--split", "train", "--k", "6", "--limit", "3", "--specs", f"oracle={specs}",
                      "--out", str(figures)])
    finally:
        sys.path.remove(str(Path(__file__).resolve().parents[1] / "benchmarks"))
    data = json.loads(figures.read_text())
    assert data["demos"] == 18 and data["replay_mismatches"] == 0
    from plans_py.data.dataset import Dataset

    with Dataset(out) as dataset:
        states = sum(int(dataset.record(i, with_states=False).seen.lengths.sum()) for i in dataset.split("train")[:3])
    assert sum(sum(counts.values()) for counts in data["tokens"].values()) == 6 * states
    oracle = data["networks"]["oracle"]
    assert oracle["exact_demo_fraction"] == 1.0 and oracle["demos_missing"] == 0
    assert sum(sum(kind.values()) for kind in oracle["perception_tokens"].values()) == 6 * states
    assert all(count == 0 for kind in oracle["perception_errors"].values() for count in kind.values())
    assert 0 <= data["ceiling_at_resolution_limit"] <= data["ceiling_strict"] <= 1
    assert oracle["exact_within_strict"] == oracle["exact_within_limit"] == 1.0
    assert oracle["token_accuracy"] == {"actions": 1.0, "perceptions": 1.0} and oracle["ece"]["perceptions"] == 0.0
