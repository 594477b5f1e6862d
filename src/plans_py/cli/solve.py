"""`plans solve`: synthesize one program per specs entry (filter x sketch ladder), resumable."""

from __future__ import annotations

import time
from pathlib import Path

import click

from plans_py.cli.common import FiniteFloat, Progress
from plans_py.cli.executor_options import executor_options
from plans_py.runtime.logs import log
from plans_py.synth.choice import CHOICES
from plans_py.synth.filtering import ACTION_THRESHOLD, FILTER_MODES, PERCEPTION_THRESHOLD, FilterConfig
from plans_py.synth.runner import BACKENDS
from plans_py.synth.sketches import PROFILES


@click.command()
@click.argument("specs", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="solutions.jsonl: one JSON line per program, appended as programs finish.")
@click.option("--emit-sketches", "emit_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Instead of solving, write every query the search could ask (each filter step x ladder step) "
              "as a self-contained Racket file under this directory; `racket FILE` prints the Rosette worker's "
              "answer.")
@click.option("--filter", "filter_mode", type=click.Choice(FILTER_MODES), default="none", show_default=True,
              help="none: every demo; static: actionconf >= 0.98 and perconf >= 0.9; dynamic: actionconf >= 0.98, "
              "then the most perception-confident 100%, 95%, 90%, 80%, ... 10% of the demos.")
@click.option("--backend", type=click.Choice(BACKENDS), default=None,
              help="rosette (Racket + Rosette 4 workers) or z3 (in process). Default: rosette if installed, else z3.")
@click.option("--profile", type=click.Choice(tuple(PROFILES)), default="paper", show_default=True,
              help="paper: the paper's ladders with real loop semantics; plans2020: the original code's "
              "bounds (bodies <= 3 actions, <= 4 loop iterations, silent exit); plans-py: the paper's ladders, "
              "several candidate programs per satisfiable step (see --choose).")
@click.option("--choose", type=click.Choice(CHOICES), default="first", show_default=True,
              help="With --profile plans-py, which consistent program to keep: the first found; or prior: the "
              "likeliest of all candidates and their rewritten surface forms under --prior; or vote: the candidate "
              "(or its IF/WHILE neighbour) that most of the seen demos the filter dropped agree with, then --prior; or "
              "posterior (Karel): vote, with --prior times how likely demo2program's generator was to draw the "
              "kept demos' worlds for each program; or bayes (Karel): the posterior's program likeliest to reproduce "
              "unseen demos, grouping the candidates that behave alike (docs/synthesizer.md).")
@click.option("--prior", "prior_path", type=click.Path(dir_okay=False, exists=True, path_type=Path), default=None,
              help="A program prior made by `plans prior DATASET --out PRIOR.json` (for every --choose but first).")
@click.option("--workers", type=click.IntRange(1), default=1, show_default=True, help="Programs solved in parallel.")
@click.option("--timeout", "timeout_s", type=FiniteFloat(0), default=60.0, show_default=True,
              help="Seconds per solver query; a stuck Rosette worker is killed and replaced.")
@click.option("--action-threshold", type=click.FloatRange(0, 1), default=ACTION_THRESHOLD, show_default=True)
@click.option("--perception-threshold", type=click.FloatRange(0, 1), default=PERCEPTION_THRESHOLD, show_default=True,
              help="Static filtering only.")
@click.option("--z3", "z3_path", type=click.Path(dir_okay=False), default=None,
              help="z3 binary for Rosette (default: $PLANS_Z3, the z3-solver package's z3, z3 on PATH, Rosette's).")
@executor_options
def solve(specs: Path, out: Path | None, emit_dir: Path | None, filter_mode: str, backend: str | None, profile: str,
          choose: str, prior_path: Path | None, workers: int, timeout_s: float, action_threshold: float,
          perception_threshold: float, z3_path: str | None, executor) -> None:
    """Synthesize a program for every entry of SPECS (written by `plans infer`).

    For each program the kept demonstrations (after filtering) are given to the solver one sketch of
    the cost ladder at a time; the first satisfiable sketch wins. Re-running the same command skips
    the programs already in --out. Provenance goes to OUT.meta.json. With --emit-sketches DIR the
    queries are written as Racket files instead, and nothing is solved.
    """
    from plans_py import api
    from plans_py.synth.runner import default_backend

    if (out is None) == (emit_dir is None):
        both = " (not both)" if out is not None else ""
        raise click.UsageError(f"give --out (solve the programs) or --emit-sketches DIR (write their queries){both}")
    if emit_dir is not None:
        from plans_py.formats.specs import check_specs

        check_specs(specs)  # every program read once, so a bad file is refused before anything is written
        _emit(specs, emit_dir, profile, FilterConfig(filter_mode, action_threshold, perception_threshold), z3_path)
        return
    if backend is None:
        backend, why = default_backend()
        choice = f"default: {backend} ({why})"
        log.info(f"backend: {choice}")
    else:
        choice = f"--backend {backend}"
    config = FilterConfig(filter_mode, action_threshold, perception_threshold)
    bar: Progress | None = None

    def on_start(total: int, todo: int) -> None:
        nonlocal bar
        if todo < total:
            log.info(f"{out}: {total - todo} of {total} programs already solved, resuming")
        bar = Progress(total, f"solve {backend}/{filter_mode}")

    start = time.perf_counter()
    try:
        job = api.SolveJob(specs, out, backend, profile, config, workers, timeout_s, z3_path, backend_choice=choice,
                           choose=choose, prior=prior_path, executor=executor)
        counts = api.solve(job, progress=lambda done: bar and bar(done), on_start=on_start).counts
    finally:
        if bar is not None:
            bar.close()
    summary = ", ".join(f"{status} {count}" for status, count in sorted(counts.items()))
    click.echo(f"{out}: {summary} ({time.perf_counter() - start:.1f} s)")


def _emit(specs: Path, emit_dir: Path, profile: str, config: FilterConfig, z3_path: str | None) -> None:
    from plans_py.synth.emit import emit_sketches
    from plans_py.synth.rosette_backend import default_tactic, find_z3
    from plans_py.synth.sketches import profile as get_profile

    z3 = find_z3(z3_path)
    count = emit_sketches(specs, emit_dir, get_profile(profile), config, z3, default_tactic(z3))
    click.echo(f"{emit_dir}: {count} query files (racket FILE answers one)")
