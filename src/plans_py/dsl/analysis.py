"""Static facts about programs that need no environment."""

from __future__ import annotations

from plans_py.dsl.ast import Action, Block, If, IfElse, Repeat, While


def action_count_bounds(block: Block) -> tuple[int, int | None]:
    """(fewest, most) actions any run of `block` can emit; most is None when unbounded (a loop)."""
    low, high = 0, 0
    for stmt in block:
        if isinstance(stmt, Action):
            s_low, s_high = 1, 1
        elif isinstance(stmt, Repeat):
            b_low, b_high = action_count_bounds(stmt.body)
            s_low = stmt.count * b_low
            s_high = None if b_high is None else stmt.count * b_high
        elif isinstance(stmt, If):
            s_low, s_high = 0, action_count_bounds(stmt.body)[1]
        elif isinstance(stmt, IfElse):
            t_low, t_high = action_count_bounds(stmt.then)
            e_low, e_high = action_count_bounds(stmt.orelse)
            s_low = min(t_low, e_low)
            s_high = None if t_high is None or e_high is None else max(t_high, e_high)
        elif isinstance(stmt, While):
            b_high = action_count_bounds(stmt.body)[1]
            s_low, s_high = 0, (0 if b_high == 0 else None)
        else:
            raise TypeError(f"not a statement: {stmt!r}")
        low += s_low
        high = None if high is None or s_high is None else high + s_high
    return low, high
