"""What `plans reproduce` checks about the machine before it makes anything: that torch can use the
GPU the config asks for, and that the disk has room for the dataset it will generate. --dry-run shows
the same and refuses the same way, so a run that cannot finish says so at once, not hours later."""

from __future__ import annotations

import shutil
from collections.abc import Collection, Mapping
from pathlib import Path

from plans_py.reproduce.config import ConfigError, ExperimentConfig
from plans_py.reproduce.stages import Stage
from plans_py.runtime.config_values import table_of

# Mean states per demonstration (the initial one included) of the datasets `plans generate` makes,
# measured on its own outputs: Karel 9.18 over the first 2,000 programs (docs/datasets.md); ViZDoom
# main 2.67-2.70 on the quick set and on 20 programs made with max_demo_length 20 (docs/vizdoom.md,
# stats.json `seen_demo_states`): a program's demos are as long as it runs, which the longest allowed
# length only caps. If-else demos are exactly 2 frames.
KAREL_MEAN_STATES = 9.2
VIZDOOM_MEAN_STATES = 2.7
# Stored (gzip'd, shuffled) bytes per raw byte of the states a demo holds, measured the same way:
# Karel 30 kB per program of 15 demos x 9.2 states x 1 kB; ViZDoom 1.53 MB per program of 50 demos
# x 2.7 frames x 19.2 kB, and the if-else set 1.15 MB per program of 50 x 2 frames. Padding frames
# (zeros up to a program's longest demo) compress to almost nothing and are not counted.
KAREL_STORED_FRACTION = 0.21
VIZDOOM_STORED_FRACTION = 0.6


def estimate_dataset_bytes(config: ExperimentConfig) -> int:
    """Bytes the dataset of `config` ([experiment] env and its [dataset] table, with the generator's
    defaults for absent keys) takes on disk once generated: data.hdf5, whose size is almost all the
    demonstrations' states.

    It counts, for every program of the three splits, its seen and unseen demonstrations, each with
    the mean number of states a demo of that dataset has (capped by [dataset] max_demo_length, at least
    min_demo_length), each state as it is stored: a Karel state is a bool grid of 8 x 8 x 16 (1 byte per
    cell), a ViZDoom frame 80 x 80 x 3 uint8; and then the measured gzip ratio of such states. The
    per-state perceptions and actions (a few bytes) and the HDF5 metadata are left out.

    It is a typical size, not an upper bound: it is within 5 % of every dataset measured (from 20
    ViZDoom and 70 Karel programs to the 35,000 of karel-full; vizdoom-paper comes out at 138 GB, the
    135 GB docs/vizdoom.md extrapolates), and a dataset of unusually long demos is larger.
    While the generator merges its shards into data.hdf5 both exist: see `peak_dataset_bytes`."""
    from plans_py.data.dataset_config import dataset_config
    from plans_py.data.defaults import KarelDatasetConfig
    from plans_py.envs.karel import NUM_CHANNELS
    from plans_py.envs.vizdoom import FRAME_SIZE

    dataset = dataset_config(table_of(config.path, config.raw, "dataset", None), config.env)
    demos = dataset.num_demo_per_program + dataset.num_test_demo_per_program
    if isinstance(dataset, KarelDatasetConfig):
        mean, state_bytes, fraction = KAREL_MEAN_STATES, dataset.height * dataset.width * NUM_CHANNELS, \
            KAREL_STORED_FRACTION
    else:
        mean, state_bytes, fraction = VIZDOOM_MEAN_STATES, FRAME_SIZE * FRAME_SIZE * 3, VIZDOOM_STORED_FRACTION
    states = min(max(mean, dataset.min_demo_length), dataset.max_demo_length)
    programs = dataset.num_total + (config.locked.num_test if config.locked is not None else 0)  # [locked] too
    return int(programs * demos * states * state_bytes * fraction)


def peak_dataset_bytes(config: ExperimentConfig) -> int:
    """Disk the generate stage needs at its peak: its shards (RUN_DIR/dataset/.partial) and the merged
    data.hdf5 exist together until the shards are removed, so twice the dataset's size."""
    return 2 * estimate_dataset_bytes(config)


def gigabytes(n: float) -> str:
    return f"{n / 1e9:.1f} GB" if n >= 1e8 else f"{n / 1e6:.1f} MB"


def nearest_existing(path: Path) -> Path:
    """`path` or its nearest parent that exists (where RUN_DIR will be made)."""
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def directory_bytes(path: Path) -> int:
    """Bytes of the files under `path` (0 where it does not exist)."""
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def disk_check(config: ExperimentConfig, run_dir: Path, stage_list: list[Stage],
               reused: Mapping[str, Path]) -> tuple[str, ConfigError | None]:
    """One line comparing the disk the dataset needs with the free space where RUN_DIR is, and the
    refusal to raise when it does not fit (else None). `reused` maps the stages copied with --reuse-from
    to their outputs there. A dataset already generated needs no space; a copied one its size there
    (copied, not linked); a partial one the generate stage's peak less what it already holds."""
    generate = next(stage for stage in stage_list if stage.name == "generate")
    where = nearest_existing(run_dir)
    free = shutil.disk_usage(where).free
    if generate.complete():
        return f"disk: the dataset is already generated; {gigabytes(free)} free at {where}", None
    if generate.name in reused:
        source = reused[generate.name]
        size = needed = directory_bytes(source)
        line = f"disk: the dataset is copied from {source} ({gigabytes(size)}), {gigabytes(free)} free at {where}"
    else:
        size, peak = estimate_dataset_bytes(config), peak_dataset_bytes(config)
        needed = max(0, peak - directory_bytes(generate.output))  # a partial run's shards are there already
        line = (f"disk: the dataset takes about {gigabytes(size)} (estimate; up to {gigabytes(peak)} while its shards "
                f"are merged), {gigabytes(free)} free at {where}")
    if needed <= free:
        return line, None
    how = "copying" if generate.name in reused else "generating"
    return line, ConfigError(
        f"{config.path}: the [dataset] table makes a {config.env} dataset of about {gigabytes(size)}; {how} it "
        f"needs up to {gigabytes(needed)} more disk, but {where} has {gigabytes(free)} free; free some space, "
        "choose another --out, or make the dataset smaller"
    )


def cuda_stages(stage_list: list[Stage], skipped: Collection[str] = ()) -> list[Stage]:
    """The stages still to run (not complete, not in `skipped`) whose command asks for a CUDA device."""
    out = []
    for stage in stage_list:
        devices = [value for flag, value in zip(stage.command, stage.command[1:], strict=False) if flag == "--device"]
        if any(device.startswith("cuda") for device in devices) and stage.name not in skipped and not stage.complete():
            out.append(stage)
    return out


def check_cuda(config: ExperimentConfig, needing: list[Stage]) -> None:
    """Refuse (ConfigError, one line) when stages need CUDA and torch cannot use it here."""
    if not needing:
        return
    import torch

    names = ", ".join(stage.name for stage in needing)
    if not torch.cuda.is_available():
        raise ConfigError(
            f"{config.path}: [experiment] device = {config.device!r}, but torch sees no CUDA GPU here "
            f"(torch.cuda.is_available() is false); stages that need it: {names}; run on a machine with a GPU, "
            "or set device = \"cpu\" in [experiment] (much slower)"
        )
    index = int(config.device.partition(":")[2] or 0)
    if index >= (count := torch.cuda.device_count()):
        raise ConfigError(
            f"{config.path}: [experiment] device = {config.device!r}, but torch sees {count} CUDA GPU(s) here "
            f"(cuda:0 to cuda:{count - 1}); stages that need it: {names}"
        )
