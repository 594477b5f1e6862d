"""The search for one program: the filter loop outside, the sketch ladder inside (Algorithms 1-2).

A ladder step that cannot fit the kept demonstrations for a reason plain to see (the straight-line
sketch when two demos differ, a one-loop sketch when no common prefix and suffix leave a repeated
body, plans_py.synth.prune) is skipped as unsat without a solver call. The first satisfiable (filter
step, ladder step) wins, so keeping more demonstrations is preferred
over a cheaper sketch, as in the paper. A ladder step that times out is skipped (its answer is
unknown) and the search goes on; if nothing is found the program's status is "timeout" when any step
timed out, "unsat" otherwise. A backend error ends the search for that program with "error".

Whatever the outcome, the line records what the filter kept: `filter_kept` lists the demonstrations of
every filter step that reached the solver, and `kept_demos` is the winning step's set when solved,
otherwise the first (largest) set the solver was given, so a failed program is not mistaken for one
whose demonstrations were all filtered away (that is `no_demos`, with `kept_demos` empty).

A profile with `candidates > 1` (`plans-py`) does not stop at the first model: at the first
satisfiable (filter step, ladder step) it collects up to that many distinct programs, and as many
again from every later ladder step costing at most `extra_cost` more, each re-checked like the first;
`choose` then keeps the first found, the likeliest under a program prior, or the one that most of the
seen demonstrations the filter dropped agree with (plans_py.synth.choice).
The profile's ladder ends with its fallback sketches (plans-py: the nested ladder,
plans_py.synth.sketches). They are asked only after every step of the paper's ladder was unsat or
timed out on every filter step, and then on each filter step in the same order; candidates come from
the part of the first satisfiable step only. With one filter step (none, static) that is the order
"ladder, then fallback"; with dynamic filtering a flat sketch on fewer demonstrations now beats a
nested one on more: on vizdoom-ifelse-medium's network specs, asking the nested sketches within each
filter step fitted them to wrong demonstrations (docs/synthesizer.md, "Nested sketches").
"""

from __future__ import annotations

from dataclasses import dataclass

from plans_py.dsl.ast import Program
from plans_py.dsl.semantics import consistent
from plans_py.dsl.syntax import parse, to_string
from plans_py.dsl.vocab import Vocabulary
from plans_py.formats.solutions import CHOICE_KEYS, RESULT_KEYS
from plans_py.formats.specs import ProgramSpec
from plans_py.synth.backend import Backend, Candidates, Demo, Query, make_demos
from plans_py.synth.choice import WITH_NEIGHBOURS, choose
from plans_py.synth.filtering import FilterConfig, filter_steps
from plans_py.synth.prior import ProgramPrior  # noqa: TC001 (a field type)
from plans_py.synth.prune import may_fit
from plans_py.synth.sketches import (
    Actions,
    FilledSketch,
    NestedIfSlot,
    NestedWhileSlot,
    Profile,
    RepeatSlot,
    Sketch,
    Slot,
    fill_for,
    hoist_common_suffix,
    run_filled,
    to_program,
)


@dataclass(frozen=True)
class SearchConfig:
    env: str
    vocab: Vocabulary
    profile: Profile
    filter: FilterConfig
    timeout_s: float = 60.0
    choose: str = "first"  # one of CHOICES (plans_py.synth.choice)
    prior: ProgramPrior | None = None  # required by the choices of NEEDS_PRIOR
    # Skip the ladder steps that plans_py.synth.prune rules out (they are unsat); False asks the solver
    # anyway, which gives the same answers more slowly (benchmarks/rosette_speed.py compares the two).
    prune: bool = True


def solve_program(spec: ProgramSpec, backend: Backend, config: SearchConfig) -> dict:
    """One line of solutions.jsonl for one program."""
    result = {key: None for key in RESULT_KEYS}
    result.update(id=spec.id, kept_demos=[], filter_kept=[], num_demos=len(spec.demos), longest_call_s=0.0,
                  total_solver_s=0.0, backend=backend.name, profile=config.profile.name, filter=config.filter.mode)
    if config.profile.candidates > 1:
        result.update({key: None for key in CHOICE_KEYS}, choose=config.choose)
    # PLANS' solver.py failed a program whenever a seen demo lacked an end token ("FAILURE - Input Problem");
    # plans2020 keeps that, paper only when no demonstration is left at all.
    if spec.dropped and (not spec.demos or config.profile.name == "plans2020"):
        return {**result, "status": "input_problem",
                "message": f"{spec.dropped} seen demonstration(s) have no usable specification"}
    ladder = config.profile.ladder(config.env)
    timeouts: list[str] = []
    tried: list[list[int]] = []  # demo indices of every filter step given to the solver, in order
    steps = [step for step in filter_steps(spec.demos, config.filter) if step.kept]
    # The ladder's sketches on every filter step first, then the fallback's (plans-py's nested sketches)
    # on every filter step: a nested sketch is expressive enough to fit a wrong demo that a smaller filter
    # step would have dropped, so it only gets the demos once no flat sketch explains any kept subset.
    parts = config.profile.parts(config.env)
    for part, step in [(part, step) for part in parts for step in steps]:
        kept = [spec.demos[i].demo_index for i in step.kept]
        if part is parts[0]:
            tried.append(kept)
            result["filter_kept"] = list(tried)
        demos = make_demos([(spec.demos[i].actions, spec.demos[i].perception_lists()) for i in step.kept])
        for ladder_step in part:
            sketch = ladder[ladder_step]
            if config.prune and not may_fit(sketch, demos, config.profile.max_iterations):
                continue  # unsat, told without a solver call (plans_py.synth.prune)
            query = Query(sketch, demos, config.vocab.num_actions, config.vocab.num_perceptions,
                          config.profile.max_iterations)
            # With candidates, a satisfiable step is asked for more at once (Backend.opening).
            opening = (backend.opening(query, config.profile.candidates, config.timeout_s)
                       if config.profile.candidates > 1 else None)
            outcome = opening.first if opening is not None else backend.solve(query, config.timeout_s)
            result["longest_call_s"] = max(result["longest_call_s"], outcome.seconds)
            result["total_solver_s"] += outcome.seconds
            if outcome.status == "unsat":
                continue
            if outcome.status == "timeout":
                timeouts.append(f"{sketch.name} (filter step {step.step})")
                continue
            placed = dict(sketch=sketch.name, ladder_step=ladder_step, filter_step=step.step,
                          filter_value=step.value, kept_demos=kept)
            if outcome.status == "error":
                return {**result, **placed, "status": "error", "message": outcome.message}
            if config.profile.candidates > 1:
                # _choose adds its calls' seconds to `result`, so it runs before `result` is copied
                dropped = make_demos([(d.actions, d.perception_lists()) for i, d in enumerate(spec.demos)
                                      if i not in step.kept]) if config.choose in WITH_NEIGHBOURS else ()
                chosen = _choose(ladder, ladder_step, outcome.filled, opening.more, demos, backend, config, timeouts,
                                 result, dropped)
                return {**result, **placed, **chosen}
            return {**result, **placed, **_accept(outcome.filled, demos, config, timeouts)}
    if not tried:
        return {**result, "status": "no_demos",
                "message": f"filter {config.filter.mode!r} kept none of the {len(spec.demos)} demonstrations"}
    status = "timeout" if timeouts else "unsat"
    message = f"timed out: {', '.join(timeouts)}" if timeouts else "no sketch of the ladder is satisfiable"
    # Every later step keeps a subset of the first, so the first set is all the solver was shown.
    return {**result, "status": status, "message": message, "kept_demos": tried[0]}


def _choose(ladder: tuple[Sketch, ...], first_step: int, first: FilledSketch, more: Candidates,
            demos: tuple[Demo, ...], backend: Backend, config: SearchConfig, timeouts: list[str], timing: dict,
            dropped: tuple[Demo, ...] = ()) -> dict:
    """The program line of a profile with candidates: enumerate from the first satisfiable step (whose
    first model is `first`, and `more` its further fillings, from Backend.opening) and the later steps
    of its part (`Profile.part`) within `extra_cost`, then choose among the programs.

    A later step is asked only when its shape (its if/while slots in order) is new: the Karel ladder's
    nine one-loop sketches differ only in the bound of the block before the loop, and asking each of
    them again would mostly find the programs of the first (the first satisfiable one per shape is
    asked). With `widest_candidates`, the widest step of every shape found (its last step in the part)
    is asked too, for programs outside the first step's bounds. Every candidate passes `_accept`'s
    checks; one that fails them is dropped (a wrong model is a backend bug, reported only when no
    candidate is left). `timing` gets the calls' seconds.
    """
    profile = config.profile
    programs: dict[str, Program] = {}  # by string, in the order found
    rejected: list[dict] = []  # the lines of models that failed the checks
    limit_cost = ladder[first_step].cost + profile.extra_cost
    # shape -> the step whose candidates it came from, in the order found
    shapes_found = {_shape(ladder[first_step]): first_step}
    part = profile.part(config.env, first_step)

    def ask(step: int, wanted: int) -> bool:
        """Ask `ladder[step]` for `wanted` programs not found yet; whether it gave any."""
        sketch = ladder[step]
        if config.prune and not may_fit(sketch, demos, profile.max_iterations):
            return False
        # What is already found and fits this sketch is excluded, so the calls go to new programs.
        found_here = [fill_for(program, sketch, config.vocab) for program in programs.values()]
        query = Query(sketch, demos, config.vocab.num_actions, config.vocab.num_perceptions, profile.max_iterations,
                      tuple(f for f in found_here if f is not None))
        return take(sketch, backend.candidates(query, wanted, config.timeout_s))

    def take(sketch: Sketch, answer: Candidates, known: tuple[FilledSketch, ...] = ()) -> bool:
        """Keep the programs of `answer` (after `known`) that pass the checks; whether it gave any."""
        if answer.calls:
            timing["longest_call_s"] = max(timing["longest_call_s"], *answer.calls)
            timing["total_solver_s"] += sum(answer.calls)
        if answer.status == "timeout" or (answer.status == "sat" and not answer.complete and answer.message):
            timeouts.append(f"{sketch.name} (candidates)")
        for filled in known + answer.fills:
            line = _accept(filled, demos, config, [])
            if line["status"] != "solved":
                rejected.append(line)
                continue
            programs.setdefault(line["program"], parse(line["program"], config.vocab))
        return bool(answer.fills)

    # The fallback (nested) sketches are asked only when the ladder proper was unsat, and the other way
    # round a fallback step never asks the ladder's cheaper steps again.
    for step in range(first_step, part.stop):
        sketch = ladder[step]
        if step == first_step:
            take(sketch, more, (first,))
        elif (sketch.cost <= limit_cost and _shape(sketch) not in shapes_found and profile.extra_candidates > 0
              and ask(step, profile.extra_candidates)):
            shapes_found[_shape(sketch)] = step
    if profile.widest_candidates > 0:
        # The widest step of each shape found, after all the steps above, so that what they found is
        # excluded and the calls go to programs that only the wider block bounds can write. Steps of a
        # shape after the one it was found at were never asked, so only that one is skipped here.
        for shape, found_at in list(shapes_found.items()):
            widest = max(step for step in part if _shape(ladder[step]) == shape)
            if widest != found_at:
                ask(widest, profile.widest_candidates)
    if not programs:
        return rejected[0] if rejected else {"status": "error", "message": "no candidate survived the checks"}
    weight = profile.bayes_likelihood_weight if config.choose == "bayes" else profile.likelihood_weight
    choice = choose(list(programs.values()), demos, config.vocab, config.choose, config.prior, dropped, weight,
                    profile.bayes_metrics)
    message = f"timed out before success: {', '.join(timeouts)}" if timeouts else None
    return {"status": "solved", "program": to_string(choice.program), "message": message,
            "choose": config.choose, "candidates": len(programs), "surface_forms": choice.forms,
            "log_prob": choice.log_prob, "runner_up_log_prob": choice.runner_up_log_prob}


def _shape(sketch: Sketch) -> tuple:
    """The kinds of a sketch's control slots in order, ("WhileSlot",), ("IfSlot", "WhileSlot"), ..., with
    the shapes of a nested slot's bodies: ("NestedWhileSlot", ("IfSlot",)) is a while holding an if."""
    return _slots_shape(sketch.slots)


def _slots_shape(slots: tuple[Slot, ...]) -> tuple:
    shape: list = []
    for slot in slots:
        if isinstance(slot, Actions):
            continue
        if isinstance(slot, NestedIfSlot):
            shape.append((type(slot).__name__, _slots_shape(slot.then), _slots_shape(slot.orelse)))
        elif isinstance(slot, (NestedWhileSlot, RepeatSlot)):
            shape.append((type(slot).__name__, _slots_shape(slot.body)))
        else:
            shape.append(type(slot).__name__)
    return tuple(shape)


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
