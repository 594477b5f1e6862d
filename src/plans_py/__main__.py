"""`python -m plans_py` is the `plans` command."""

from plans_py.cli import main

main()
