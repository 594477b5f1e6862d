"""Moved to plans_py.formats.specs (issue 14: one home per file format). This name is kept only for
tests written against the old path; new code imports plans_py.formats.specs."""

from plans_py.formats.specs import DemoSpec, ProgramSpec, Specs, SpecsError, SpecsWriter, exact_demo_spec

__all__ = ["DemoSpec", "ProgramSpec", "Specs", "SpecsError", "SpecsWriter", "exact_demo_spec"]
