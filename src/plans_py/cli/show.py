"""`plans show`: print a program of a dataset and render its demonstrations."""

from __future__ import annotations

from pathlib import Path

import click

from plans_py.data.dataset import Dataset, DatasetError


@click.command()
@click.argument("dataset_dir", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.argument("program_id")
@click.option("--demo", "demo_index", type=click.IntRange(0), default=0, show_default=True,
              help="Which seen demonstration to render.")
@click.option("--unseen", is_flag=True, help="Render an unseen (test) demonstration instead.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path),
              help="Write the demonstration as a PNG strip (.png) or an animation (.gif).")
def show(dataset_dir: Path, program_id: str, demo_index: int, unseen: bool, out: Path | None) -> None:
    """Print PROGRAM_ID's program and one demonstration (actions, perceptions, states).

    PROGRAM_ID is a group name from id.txt, or its line number in id.txt.
    """
    from plans_py.dsl.syntax import parse, to_string
    from plans_py.envs import environment
    from plans_py.guards import check_output, dataset_files

    if out is not None:
        # Before the dataset is opened: a symlink or hard link named --out may point at one of its files.
        if out.suffix.lower() not in (".png", ".gif"):
            raise click.BadParameter(f"{out}: must end in .png or .gif", param_hint="--out")
        check_output(out, "image", dataset_files(dataset_dir))
    with Dataset(dataset_dir) as dataset:
        if program_id.isdigit() and not dataset.has_group(program_id):
            index = int(program_id)
            if index >= len(dataset.ids):
                raise DatasetError(f"{dataset_dir}/id.txt has {len(dataset.ids)} ids; line {index} does not exist")
            program_id = dataset.ids[index]
        if program_id not in dataset.ids:
            raise DatasetError(
                f"{dataset_dir}/id.txt: no id {program_id!r} (give an id listed there, or its line number)"
            )
        record = dataset.record(program_id)
        vocab, env = dataset.vocab, environment(dataset.env)
        demos = record.unseen if unseen else record.seen
        if demo_index >= len(demos):
            kind = "unseen" if unseen else "seen"
            raise DatasetError(f"{program_id} has {len(demos)} {kind} demos; --demo {demo_index} does not exist")
        click.echo(f"{program_id}\n  {to_string(parse(record.program.tolist(), vocab))}")
        actions = demos.demo_actions(demo_index)
        perceptions = demos.demo_perceptions(demo_index)
        names = [vocab.actions[a] for a in actions]
        kind = "unseen" if unseen else "seen"
        click.echo(f"{kind} demo {demo_index}: {len(actions)} actions: {' '.join(names)}")
        for t, vector in enumerate(perceptions):
            true = [vocab.perception_names[p] for p, value in enumerate(vector) if value]
            step = "start" if t == 0 else f"after {names[t - 1]}"
            click.echo(f"  state {t:2d} ({step}): {', '.join(true) or '-'}")
        states = demos.states[demo_index, : len(actions) + 1]
        if out is None:
            for t, state in enumerate(states):
                click.echo(f"state {t}:\n{env.describe_observation(state)}")
            return
        from plans_py.envs.karel_render import demo_labels, render_strip, save_gif
        from plans_py.runtime.files import atomic_path

        frames = [env.render_observation(state) for state in states]
        labels = []
        for label, vector in zip(demo_labels(names), perceptions, strict=True):
            shown = env.perception_label(vector)  # "" where the picture shows the perceptions (Karel)
            labels.append(f"{label}\n{shown}" if shown else label)
        with atomic_path(out) as tmp:
            if out.suffix.lower() == ".gif":
                save_gif(tmp, frames, labels)
            else:
                render_strip(frames, labels).save(tmp, format="PNG")
        click.echo(f"wrote {out}")
