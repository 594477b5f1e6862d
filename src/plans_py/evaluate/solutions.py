"""Moved to plans_py.formats.solutions (issue 14: one home per file format). This name is kept only
for tests written against the old path; new code imports plans_py.formats.solutions."""

from plans_py.formats.solutions import Solution, SolutionsError, SolutionsFile, read_solutions

__all__ = ["Solution", "SolutionsError", "SolutionsFile", "read_solutions"]
