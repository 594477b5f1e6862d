"""`plans infer`: specifications (specs.h5) from a trained network, or from ground truth (--oracle)."""

from __future__ import annotations

from pathlib import Path

import click

from plans_py.cli.common import check_device_option


def _network(checkpoint: str) -> Path:
    """--checkpoint: a run directory where one exists at that path, else a shipped network's."""
    if Path(checkpoint).is_dir():
        return Path(checkpoint)
    from plans_py.neural.shipped import resolve_network

    return resolve_network(checkpoint)


def _list_networks(context: click.Context, _option, value: bool) -> None:
    if not value or context.resilient_parsing:
        return
    from plans_py.neural.shipped import networks_dir, shipped_networks

    networks = shipped_networks()
    for network in networks.values():
        click.echo(network.line())
    if not networks:
        click.echo(f"no shipped networks in {networks_dir()}")
    context.exit()


@click.command()
@click.argument("dataset_dir", type=click.Path(file_okay=False, path_type=Path))
@click.argument("run_dir", type=click.Path(file_okay=False, path_type=Path), required=False)
@click.option("--oracle", is_flag=True, help="Use the ground truth (confidence 1) instead of a network.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="specs.h5 to write.")
@click.option("--split", type=click.Choice(("train", "test", "val")), default="test", show_default=True)
@click.option("--k", type=click.IntRange(1), default=None, help="Seen demonstrations per program (default: all).")
@click.option("--batch-size", type=click.IntRange(1), default=32, show_default=True, help="Network inference only.")
@click.option("--device", default="cpu", show_default=True, callback=check_device_option,
              help="Network inference only (cpu, cuda, cuda:N).")
@click.option("--noise", type=click.FloatRange(0, 1, max_open=True), default=0.0, show_default=True,
              help="--oracle only: corrupt each token with this probability, with a low confidence.")
@click.option("--seed", type=int, default=0, show_default=True, help="--oracle only: seed of the noise.")
@click.option("--step", type=click.IntRange(1), default=None,
              help="Network only: the checkpoint kept at this step (RUN_DIR/checkpoints/step_N.pt, see "
                   "[train] keep_checkpoints) instead of the last one.")
@click.option("--tta", type=click.Choice(("none", "mirror")), default="none", show_default=True,
              help="Network only: 'mirror' also reads every ViZDoom demonstration mirrored left-right and "
                   "decodes the average of the two readings (aligned and paired networks; twice the time).")
@click.option("--checkpoint", "checkpoint", metavar="NAME|RUN_DIR",
              help="The network: a shipped one by name (see --list-checkpoints) or a run directory; the same "
                   "as giving RUN_DIR.")
@click.option("--list-checkpoints", is_flag=True, is_eager=True, expose_value=False, callback=_list_networks,
              help="List the shipped networks, with the data they were trained on and their specs' quality, "
                   "and exit.")
@click.option("--calibrate", is_flag=True,
              help="Network only: fit one temperature for the actions and one for the perceptions on the val "
                   "split (aligned and paired networks) and divide the logits by them: same tokens, confidences "
                   "closer to the accuracy.")
def infer(dataset_dir: Path, run_dir: Path | None, oracle: bool, out: Path, split: str, k: int | None,
          batch_size: int, device: str, noise: float, seed: int, step: int | None, tta: str,
          checkpoint: str | None, calibrate: bool) -> None:
    """Write OUT (specs.h5): per program and seen demonstration, the inferred actions and perceptions
    with a confidence per token.

    \b
      plans infer DATASET_DIR RUN_DIR --out specs.h5      the trained network in RUN_DIR
      plans infer DATASET_DIR --checkpoint karel-full --out specs.h5   a shipped network
      plans infer DATASET_DIR --oracle --out specs.h5     ground truth (every token exact, confidence 1)
      plans infer DATASET_DIR --oracle --noise 0.02 --seed 1 --out noisy.h5
    """
    if checkpoint is not None:
        if run_dir is not None:
            raise click.UsageError("give the network as RUN_DIR or as --checkpoint, not both")
        run_dir = _network(checkpoint)
    if oracle == (run_dir is not None):
        raise click.UsageError("give either a trained network (RUN_DIR or --checkpoint) or --oracle, not both "
                               "or neither")
    if not oracle and noise:
        raise click.UsageError("--noise is for --oracle specs only")
    if oracle and tta != "none":
        raise click.UsageError("--tta is for a network's specs only, not --oracle")
    if oracle and calibrate:
        raise click.UsageError("--calibrate is for a network's specs only, not --oracle")
    if oracle and step is not None:
        raise click.UsageError("--step is for a network's kept checkpoints only, not --oracle")

    from plans_py import api

    with _bar() as bar:
        if oracle:
            result = api.infer_oracle(dataset_dir, out, split=split, k=k, noise=noise, seed=seed, progress=bar)
        else:
            try:
                import plans_py.neural.infer  # noqa: F401  (torch: not every installation has it)
            except ImportError as error:
                raise click.ClickException(f"network inference is unavailable here ({error}); use --oracle") from None

            result = api.infer_network(dataset_dir, run_dir, out, split=split, k=k, batch_size=batch_size,
                                       device=device, step=step, tta=tta, calibrate=calibrate, progress=bar)
    summary = result.summary
    click.echo(", ".join(f"{key}: {value}" for key, value in summary.items() if key != "calibration"))


class _bar:
    """A progress bar fed `(done)` by the oracle or `(done, total)` by the network (the split size is
    read inside them)."""

    def __enter__(self):
        self.bar = None
        return self

    def __call__(self, done: int, total: int | None = None) -> None:
        if self.bar is None:
            import sys

            from tqdm import tqdm

            from plans_py.runtime.logs import progress_hidden

            self.bar = tqdm(total=total, desc="infer", unit="prog", file=sys.stderr, dynamic_ncols=True,
                            disable=progress_hidden())
        self.bar.update(done - self.bar.n)

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            self.bar.close()

