"""`plans reproduce --reuse-from OTHER_RUN`: start a run from another run's finished dataset and networks.

Several configs share a dataset and a network and differ only in what is done with them (the quick
configs and their k-sweep, spec-quality and program-choice variants). Generating and training again
costs the most time of such a run (an hour and more for ViZDoom on a CPU) and gives the same bits, so
a stage that is not complete in RUN_DIR may be copied from OTHER_RUN when:

* OTHER_RUN was made by `plans reproduce` (it has a stages.json) and the stage is complete there;
* the config values the stage depends on, its inputs' included, are the ones OTHER_RUN recorded for it
  (so the same [dataset] table, and for a network the same [train] table and seed), except that
  OTHER_RUN may have kept more checkpoints (`[train] keep_checkpoints`: extra files, the same weights);
* RUN_DIR has nothing at that stage's output yet (a partial output is resumed by its own stage instead).

Only the generate and train stages are reused: everything after them is minutes, and belongs to the
config being run. OTHER_RUN is only read; its files are copied (not linked), so nothing this run does
can change it. What was reused, from where, and the time the stage took there go to timing.json.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from plans_py.formats.run_layout import RunLayout
from plans_py.reproduce.config import ConfigError, ExperimentConfig
from plans_py.reproduce.stages import UNSET, Stage, changed_setting, read_settings, stages

# Stages whose outputs may come from another run: the expensive ones that the later stages only read.
REUSABLE = ("generate", "train seed ")
# Keys whose larger value only adds files beside the same output: OTHER_RUN's list may contain ours.
SUPERSET_KEYS = frozenset({"[train] keep_checkpoints"})


@dataclass(frozen=True)
class Reuse:
    """One stage to copy: its output in OTHER_RUN and where it goes in RUN_DIR."""

    stage: str
    source: Path
    target: Path


def mismatch(recorded: Mapping[str, object], wanted: Mapping[str, object]) -> str | None:
    """Why a stage recorded with `recorded` cannot stand for one with `wanted`, or None when it can."""
    changed = changed_setting(recorded, wanted, may_grow=SUPERSET_KEYS)
    if changed is None:
        return None
    key, old, new = changed
    return f"{key} = {_shown(new)} here, {_shown(old)} there"


def _shown(value: object) -> str:
    return UNSET if value is UNSET else repr(value)


def plan_reuse(config: ExperimentConfig, run_dir: Path, other: Path,
               stage_list: list[Stage]) -> tuple[list[Reuse], list[str]]:
    """The stages of `stage_list` to copy from `other`, and one line for each reusable stage that is not
    (already complete here, partial here, incomplete there, or made with other settings)."""
    recorded_path = RunLayout(other).settings
    recorded = read_settings(recorded_path)
    if recorded is None:
        raise ConfigError(f"--reuse-from {other}: no {recorded_path.name} there; only a run directory made by "
                          "`plans reproduce` can be reused")
    if other.resolve() == run_dir.resolve():
        raise ConfigError(f"--reuse-from {other}: that is the run directory itself (--out)")
    theirs = {stage.name: stage for stage in stages(config, other)}
    plan, skipped = [], []
    for stage in stage_list:
        if not stage.name.startswith(REUSABLE):
            continue
        source = theirs[stage.name]
        if stage.complete():
            skipped.append(f"{stage.name}: complete here already")
        elif stage.output.exists():
            skipped.append(f"{stage.name}: {stage.output} exists (partial), so its own stage resumes it; delete it "
                           f"to copy {source.output} instead")
        elif stage.name not in recorded or not source.complete():
            skipped.append(f"{stage.name}: not complete in {other}")
        elif (why := mismatch(recorded[stage.name], stage.settings)) is not None:
            skipped.append(f"{stage.name}: made with other settings in {other} ({why})")
        else:
            plan.append(Reuse(stage.name, source.output, stage.output))
    return plan, skipped


def copy_output(reuse: Reuse) -> None:
    """Copy one stage's output whole, under a temporary name first, so a crash leaves no half output
    that a later run would take for its own (clean_incomplete removes the temporary name)."""
    tmp = reuse.target.parent / f".{reuse.target.name}.tmp"
    if tmp.exists():
        shutil.rmtree(tmp)
    reuse.target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copytree(reuse.source, tmp)
    tmp.rename(reuse.target)


def source_seconds(other: Path, stage: str) -> float | None:
    """The wall time `stage` took in OTHER_RUN (its timing.json), when it was recorded there."""
    try:
        return json.loads(RunLayout(other).timing.read_text())["stages_s"][stage]
    except (OSError, ValueError, KeyError, TypeError):
        return None
