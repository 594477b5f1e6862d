"""`plans solve --emit-sketches DIR`: every solver query of a specs file as a self-contained Racket file.

The search (plans_py.synth.search) asks one query per (filter step, ladder step) until one is sat; this
writes all of them, without solving, so that a query can be run, read or timed on its own:
`racket FILE` prints the same answer line as the Rosette worker, `(sat FILL ...)` or `(unsat)`
(docs/synthesizer.md, "Emitted sketches"). Each file requires the packaged worker.rkt by its absolute
path and calls its `run-query` on the query as a quoted S-expression, the very line the backend sends.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from plans_py.formats.specs import ProgramSpec
from plans_py.runtime.files import write_text_atomic
from plans_py.synth.backend import Query, make_demos
from plans_py.synth.filtering import FilterConfig, filter_steps
from plans_py.synth.rosette_backend import WORKER, encode_query
from plans_py.synth.sketches import Profile


@dataclass(frozen=True)
class EmittedQuery:
    program_id: str
    filter_step: int | None  # None for filter `none` (one step)
    filter_value: float | None
    ladder_step: int
    query: Query

    @property
    def file_name(self) -> str:
        """`ID/fF_lLL_SKETCH.rkt` (`ID/lLL_SKETCH.rkt` with filter `none`); characters of the id other
        than letters, digits, `.`, `_` and `-` become `_` (ids are file names here)."""
        safe_id = re.sub(r"[^A-Za-z0-9._-]", "_", self.program_id)
        step = "" if self.filter_step is None else f"f{self.filter_step}_"
        return f"{safe_id}/{step}l{self.ladder_step:02d}_{self.query.sketch.name}.rkt"


def program_queries(spec: ProgramSpec, env: str, num_actions: int, num_perceptions: int, profile: Profile,
                    filter_config: FilterConfig) -> Iterator[EmittedQuery]:
    """Every query `solve_program` could ask for `spec`, in its order (filter steps outside, ladder inside)."""
    # solve_program answers such a program `input_problem` without a query (docs/synthesizer.md, Outcomes).
    if spec.dropped and (not spec.demos or profile.name == "plans2020"):
        return
    for step in filter_steps(spec.demos, filter_config):
        if not step.kept:
            continue
        demos = make_demos([(spec.demos[i].actions, spec.demos[i].perception_lists()) for i in step.kept])
        for ladder_step, sketch in enumerate(profile.ladder(env)):
            query = Query(sketch, demos, num_actions, num_perceptions, profile.max_iterations)
            yield EmittedQuery(spec.id, step.step, step.value, ladder_step, query)


def racket_file(emitted: EmittedQuery, z3: str | None, worker: Path = WORKER, tactic: str | None = None) -> str:
    """The text of one self-contained query file. `z3` and `tactic` are the binary and default tactic
    `plans solve` would give Rosette (so the file answers with the worker's model); $PLANS_Z3 overrides
    the binary when the file runs."""
    z3_expr = f'(or (getenv "PLANS_Z3") {_racket_string(z3)})' if z3 else '(getenv "PLANS_Z3")'
    tactic_arg = f" #:tactic {_racket_string(tactic)}" if tactic else ""
    query = emitted.query
    return "\n".join((
        "#lang racket/base",
        f";; plans solve --emit-sketches: program {emitted.program_id!r}, filter step {emitted.filter_step}"
        f" ({emitted.filter_value}), ladder step {emitted.ladder_step} (sketch {query.sketch.name}),",
        f";; {len(query.demos)} demonstration(s). `racket THIS-FILE` prints the Rosette worker's answer line:",
        ";; (sat FILL ...) or (unsat). The query format is described in worker.rkt's header.",
        f"(require (file {_racket_string(str(worker))}))",
        f"(run-query '{encode_query(query)}",
        f"           #:z3 {z3_expr}{tactic_arg})",
        "",
    ))


def _racket_string(text: str) -> str:
    """A Racket string literal (backslashes and quotes escaped; paths hold no other special characters)."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def emit_sketches(specs_path: str | Path, out_dir: str | Path, profile: Profile, filter_config: FilterConfig,
                  z3: str | None, tactic: str | None = None) -> int:
    """Write every query of every program of `specs_path` under `out_dir`; returns the number of files.
    Each file is written atomically; the specs are only read."""
    from plans_py.dsl.vocab import vocabulary
    from plans_py.formats.specs import Specs

    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"{out_dir}: --emit-sketches names a directory, and this is a file")
    count = 0
    with Specs(specs_path) as specs:
        vocab = vocabulary(specs.env)
        profile.ladder(specs.env)  # fail before writing anything on an environment without a ladder
        for spec in specs:
            for emitted in program_queries(spec, specs.env, vocab.num_actions, vocab.num_perceptions, profile,
                                           filter_config):
                path = out_dir / emitted.file_name
                path.parent.mkdir(parents=True, exist_ok=True)
                write_text_atomic(path, racket_file(emitted, z3, tactic=tactic))
                count += 1
    return count
