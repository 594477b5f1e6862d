"""The choices of every click.Choice option, as `plans ... --help`, README.md and docs/*.md show them.

A choice added to the code (`--arch paired`) and left out of the help or of a synopsis such as
`--arch plans|aligned` misleads a reader without failing anything else, so the lists are checked here.
"""

from __future__ import annotations

import re
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from plans_py.cli import cli

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

# `--OPTION a|b|c` (also `--OPTION=a|b` and click's own `--OPTION [a|b]`): an option and the values it lists.
SYNOPSIS = re.compile(r"--(?P<option>[a-z][a-z0-9-]*)[ =]\[?(?P<values>[\w.+-]+(?:\|[\w.+-]+)+)")
# `a|b|c` alone, as an option's help may list its values.
ALTERNATIVES = re.compile(r"[\w.+-]+(?:\|[\w.+-]+)+")


def walk(command: click.Command, path: tuple[str, ...]):
    yield path, command
    if isinstance(command, click.Group):
        for name in sorted(command.commands):
            yield from walk(command.commands[name], (*path, name))


COMMANDS = dict(walk(cli, ("plans",)))


def choice_options(command: click.Command) -> list[click.Option]:
    return [p for p in command.params if isinstance(p, click.Option) and isinstance(p.type, click.Choice)]


def long_names(option: click.Option) -> list[str]:
    return [name[2:] for name in option.opts + option.secondary_opts if name.startswith("--")]


# Every long option name with a Choice type, to the choice sets it has across commands.
CHOICES: dict[str, set[frozenset[str]]] = {}
for _command in COMMANDS.values():
    for _option in choice_options(_command):
        for _name in long_names(_option):
            CHOICES.setdefault(_name, set()).add(frozenset(_option.type.choices))


def rendered_help(path: tuple[str, ...]) -> str:
    result = CliRunner().invoke(cli, [*path[1:], "--help"], terminal_width=100)
    assert result.exit_code == 0, result.output
    return result.output


def named_choices(text: str, choices) -> set[str]:
    """The choices that `text` names as words (`plans` in "plans (the paper's", not in "plans-py" or
    "--plans"); case matters, so "Ray actors" does not name the choice `ray`."""
    return {c for c in choices if re.search(rf"(?<![\w-]){re.escape(c)}(?![\w-])", text)}


def synopses(text: str) -> list[tuple[str, set[str]]]:
    return [(m["option"], set(m["values"].split("|"))) for m in SYNOPSIS.finditer(text)]


def test_the_walk_finds_the_subcommands():
    assert {("plans", "train"), ("plans", "solve"), ("plans", "generate", "vizdoom")} <= set(COMMANDS)
    assert "arch" in CHOICES and "filter" in CHOICES


@pytest.mark.parametrize("path", list(COMMANDS), ids=" ".join)
def test_help_lists_every_choice_of_its_options(path):
    """click shows a Choice as `--OPTION [a|b|c]` unless a metavar hides it; every `--OPTION a|b`
    in the rendered help (the command's own text included) lists that option's real choices."""
    command = COMMANDS[path]
    text = rendered_help(path)
    options = {name: option for option in choice_options(command) for name in long_names(option)}
    for option in choice_options(command):
        shown = "[" + "|".join(option.type.choices) + "]"
        assert shown in text, f"{' '.join(path)} --help does not show {option.opts[0]} {shown}"
    for name, values in synopses(text):
        if name in options:
            assert values == set(options[name].type.choices), f"{' '.join(path)} --help: --{name} {values}"


@pytest.mark.parametrize("path", list(COMMANDS), ids=" ".join)
def test_an_option_help_that_names_some_choices_names_them_all(path):
    """A help text that describes two or more of its choices ("plans (...) or aligned"), or lists
    them as `a|b`, describes or lists every one, so a new choice cannot hide behind an old list."""
    for option in choice_options(COMMANDS[path]):
        help_text = option.help or ""
        named = named_choices(help_text, option.type.choices)
        if len(named) >= 2:
            missing = set(option.type.choices) - named
            assert not missing, f"{' '.join(path)} {option.opts[0]}: the help omits {sorted(missing)}"
        for listed in ALTERNATIVES.finditer(help_text):
            values = set(listed[0].split("|"))
            if len(values & set(option.type.choices)) >= 2:
                assert values == set(option.type.choices), f"{' '.join(path)} {option.opts[0]}: {listed[0]}"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_docs_synopses_list_the_real_choices(doc):
    """Each `--OPTION a|b|c` in README.md and docs/*.md, for an option that some `plans` command has
    as a Choice, lists exactly the choices of one such command (options of other tools, such as a
    benchmark script's `--solve`, and free-form ones such as `--device` are not checked)."""
    wrong = []
    for number, line in enumerate(doc.read_text().splitlines(), 1):
        for name, values in synopses(line):
            if name in CHOICES and frozenset(values) not in CHOICES[name]:
                real = " or ".join("|".join(sorted(s)) for s in CHOICES[name])
                wrong.append(f"{doc.name}:{number}: --{name} {'|'.join(sorted(values))} (real: {real})")
    assert not wrong, "\n".join(wrong)


def test_the_synopsis_pattern():
    assert synopses("plans solve --filter none|static|dynamic [--backend rosette|z3]") == [
        ("filter", {"none", "static", "dynamic"}), ("backend", {"rosette", "z3"})]
    assert synopses("--profile [paper|plans2020|plans-py]") == [("profile", {"paper", "plans2020", "plans-py"})]
    assert synopses("--out FILE") == []
    assert named_choices("plans (the paper's seq2seq) or aligned; not plans-py", ("plans", "aligned", "paired")) == {
        "plans", "aligned"}
