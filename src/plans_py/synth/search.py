"""The search for one program: the filter loop outside, the sketch ladder inside (Algorithms 1-2).

The first satisfiable (filter step, ladder step) wins, so keeping more demonstrations is preferred
over a cheaper sketch, as in the paper. A ladder step that times out is skipped (its answer is
unknown) and the search goes on; if nothing is found the program's status is "timeout" when any step
timed out, "unsat" otherwise. A backend error ends the search for that program with "error".

Whatever the outcome, the line records what the filter kept: `filter_kept` lists the demonstrations of
every filter step that reached the solver, and `kept_demos` is the winning step's set when solved,
otherwise the first (largest) set the solver was given, so a failed program is not mistaken for one
whose demonstrations were all filtered away (that is `no_demos`, with `kept_demos` empty).
"""

from __future__ import annotations

from dataclasses import dataclass

from plans_py.dsl.semantics import consistent
from plans_py.dsl.syntax import to_string
from plans_py.dsl.vocab import Vocabulary
from plans_py.formats.solutions import RESULT_KEYS
from plans_py.formats.specs import ProgramSpec
from plans_py.synth.backend import Backend, Query, make_demos
from plans_py.synth.filtering import FilterConfig, filter_steps
from plans_py.synth.sketches import Profile, hoist_common_suffix, run_filled, to_program


@dataclass(frozen=True)
class SearchConfig:
    env: str
    vocab: Vocabulary
    profile: Profile
    filter: FilterConfig
    timeout_s: float = 60.0


def solve_program(spec: ProgramSpec, backend: Backend, config: SearchConfig) -> dict:
    """One line of solutions.jsonl for one program."""
    result = {key: None for key in RESULT_KEYS}
    result.update(id=spec.id, kept_demos=[], filter_kept=[], num_demos=len(spec.demos), longest_call_s=0.0,
                  total_solver_s=0.0, backend=backend.name, profile=config.profile.name, filter=config.filter.mode)
    # PLANS' solver.py failed a program whenever a seen demo lacked an end token ("FAILURE - Input Problem");
    # plans2020 keeps that, paper only when no demonstration is left at all.
    if spec.dropped and (not spec.demos or config.profile.name == "plans2020"):
        return {**result, "status": "input_problem",
                "message": f"{spec.dropped} seen demonstration(s) have no usable specification"}
    ladder = config.profile.ladder(config.env)
    timeouts: list[str] = []
    tried: list[list[int]] = []  # demo indices of every filter step given to the solver, in order
    for step in filter_steps(spec.demos, config.filter):
        if not step.kept:
            continue
        tried.append([spec.demos[i].demo_index for i in step.kept])
        result["filter_kept"] = list(tried)
        demos = make_demos([(spec.demos[i].actions, spec.demos[i].perception_lists()) for i in step.kept])
        for ladder_step, sketch in enumerate(ladder):
            query = Query(sketch, demos, config.vocab.num_actions, config.vocab.num_perceptions,
                          config.profile.max_iterations)
            outcome = backend.solve(query, config.timeout_s)
            result["longest_call_s"] = max(result["longest_call_s"], outcome.seconds)
            result["total_solver_s"] += outcome.seconds
            if outcome.status == "unsat":
                continue
            if outcome.status == "timeout":
                timeouts.append(f"{sketch.name} (filter step {step.step})")
                continue
            placed = dict(sketch=sketch.name, ladder_step=ladder_step, filter_step=step.step,
                          filter_value=step.value, kept_demos=tried[-1])
            if outcome.status == "error":
                return {**result, **placed, "status": "error", "message": outcome.message}
            return {**result, **placed, **_accept(outcome.filled, demos, config, timeouts)}
    if not tried:
        return {**result, "status": "no_demos",
                "message": f"filter {config.filter.mode!r} kept none of the {len(spec.demos)} demonstrations"}
    status = "timeout" if timeouts else "unsat"
    message = f"timed out: {', '.join(timeouts)}" if timeouts else "no sketch of the ladder is satisfiable"
    # Every later step keeps a subset of the first, so the first set is all the solver was shown.
    return {**result, "status": status, "message": message, "kept_demos": tried[0]}


def _accept(filled, demos, config: SearchConfig, timeouts: list[str]) -> dict:
    """Turn a model into the program line, re-checking it independently of the backend."""
    filled = hoist_common_suffix(filled)
    try:
        program = to_program(filled, config.vocab)
    except ValueError as error:
        return {"status": "error", "message": str(error)}
    limit = max(len(d.actions) for d in demos)
    for j, demo in enumerate(demos):
        if run_filled(filled, demo.perceptions, config.profile.max_iterations, limit) != demo.actions:
            return {"status": "error", "program": to_string(program),
                    "message": f"backend model does not reproduce kept demo {j} in the sketch semantics"}
        if config.profile.verify_with_dsl and not consistent(program, config.vocab, demo.actions, demo.perceptions):
            return {"status": "error", "program": to_string(program),
                    "message": f"program does not reproduce kept demo {j} under the dsl interpreter"}
    message = f"timed out before success: {', '.join(timeouts)}" if timeouts else None
    return {"status": "solved", "program": to_string(program), "message": message}
