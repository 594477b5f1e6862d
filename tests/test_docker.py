"""docker/Dockerfile, checked statically against the repository and the Makefile.

No container registry is reachable from our machines, so the image is never built here: this file
reads the Dockerfile (a small parser of its instructions) and checks what a build would need. Every
COPY source exists in the build context; the image has, at the same places relative to its WORKDIR,
everything `make test` reads (the Makefile, pyproject.toml, src/, tests/ and the files the tests
open); a symlink that COPY carries into the image points at a copied path; the image installs with
the Makefile's own install scripts (and scripts/install-rosette.sh where it installs Racket), stamps
the venv as `make install` does so that `make test` does not install again, and has no ENTRYPOINT, so
that `docker run IMAGE make test` runs make.
"""

from __future__ import annotations

import fnmatch
import json
import os
import re
import shlex
import shutil
import subprocess
import tomllib
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCKERFILE = ROOT / "docker" / "Dockerfile"
MAKEFILE = ROOT / "Makefile"
SCRIPT = re.compile(r"(?<![\w/.-])scripts/[\w.-]+\.sh\b")


# --- The Dockerfile ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Instruction:
    keyword: str  # upper case: FROM, RUN, COPY, ...
    args: str  # the rest, its continuation lines joined
    line: int  # where it starts

    def exec_form(self) -> list[str] | None:
        """The JSON array of `CMD ["plans", "--help"]`, or None for the shell form."""
        if self.args.startswith("["):
            try:
                return json.loads(self.args)
            except json.JSONDecodeError:
                return None
        return None


def parse_dockerfile(text: str) -> list[Instruction]:
    """The instructions of a Dockerfile. A line ending in a backslash continues on the next; comment
    and empty lines are dropped, also within a continuation, as Docker drops them. Only the default
    escape character is supported."""
    instructions: list[Instruction] = []
    pending: list[str] | None = None
    start = 0
    for number, raw in enumerate(text.splitlines(), 1):
        stripped = raw.strip()
        if pending is None and re.match(r"#\s*escape\s*=", stripped) and not instructions:
            raise ValueError(f"line {number}: escape directives are not supported")
        if not stripped or stripped.startswith("#"):
            continue
        if pending is None:
            pending, start = [], number
        if stripped.endswith("\\"):
            pending.append(stripped[:-1].strip())
            continue
        pending.append(stripped)
        keyword, _, args = " ".join(part for part in pending if part).partition(" ")
        instructions.append(Instruction(keyword.upper(), args.strip(), start))
        pending = None
    if pending is not None:
        raise ValueError(f"line {start}: the last instruction ends in a continuation")
    return instructions


def expand(text: str, variables: dict[str, str]) -> str:
    """$NAME and ${NAME} as Docker (and the shell, for a RUN's environment) substitute them."""
    def value(match: re.Match) -> str:
        name = match["braced"] or match["bare"]
        return variables.get(name, match[0])
    return re.sub(r"\$(?:\{(?P<braced>\w+)\}|(?P<bare>\w+))", value, text)


@dataclass(frozen=True)
class Copy:
    sources: list[str]
    dest: PurePosixPath  # absolute: joined to the WORKDIR in force
    directory: bool  # dest names a directory the sources go into (not the copy itself)
    line: int


@dataclass
class Image:
    """The last stage of a Dockerfile, as the checks need it."""
    base: str
    workdir: PurePosixPath
    env: dict[str, str]
    args: dict[str, str]
    copies: list[Copy]
    runs: list[str]  # shell commands, variables of ENV and ARG substituted
    entrypoint: Instruction | None
    cmd: Instruction | None


def read_image(instructions: list[Instruction]) -> Image:
    image = Image("", PurePosixPath("/"), {}, {}, [], [], None, None)
    for instruction in instructions:
        keyword, args = instruction.keyword, instruction.args
        variables = {**image.args, **image.env}
        if keyword == "FROM":  # a new stage: only the last one is the image
            image = Image(args.split()[0], PurePosixPath("/"), {}, {}, [], [], None, None)
        elif keyword == "WORKDIR":
            image.workdir = image.workdir / expand(args, variables)
        elif keyword == "ENV":
            if "=" not in args.split()[0]:  # the old `ENV KEY VALUE` form
                key, _, value = args.partition(" ")
                image.env[key] = expand(value.strip(), variables)
            else:
                for pair in shlex.split(args):
                    key, _, value = pair.partition("=")
                    image.env[key] = expand(value, {**image.args, **image.env})
        elif keyword == "ARG":
            key, _, value = args.partition("=")
            image.args[key.strip()] = expand(value.strip().strip('"'), variables)
        elif keyword in ("COPY", "ADD"):
            parts = instruction.exec_form() or shlex.split(args)
            flags = [p for p in parts if p.startswith("--")]
            if any(flag.startswith("--from") for flag in flags):
                continue  # from another stage or image, not from the build context
            paths = [expand(p, variables) for p in parts if not p.startswith("--")]
            sources, dest = paths[:-1], paths[-1]
            directory = dest.endswith("/") or dest in (".", "./") or len(sources) > 1
            image.copies.append(Copy(sources, image.workdir / dest, directory, instruction.line))
        elif keyword == "RUN":
            image.runs.append(expand(args, variables))
        elif keyword == "ENTRYPOINT":
            image.entrypoint = instruction
        elif keyword == "CMD":
            image.cmd = instruction
    return image


def image_place(image: Image, repo_path: str) -> PurePosixPath | None:
    """Where the file or directory repo_path (relative to the build context) lands in the image."""
    path = PurePosixPath(os.path.normpath(repo_path))
    place = None
    for copy in image.copies:  # a later COPY overwrites an earlier one
        for source in copy.sources:
            source_path = PurePosixPath(os.path.normpath(source))
            top = copy.dest / source_path.name if copy.directory and not (ROOT / source).is_dir() else copy.dest
            if path == source_path:
                place = top
            elif source_path == PurePosixPath(".") or source_path in path.parents:
                place = top / path.relative_to(source_path)
    return place


# --- The Makefile ----------------------------------------------------------------------------------

def makefile_rules(text: str) -> tuple[dict[str, str], dict[str, tuple[list[str], list[str]]]]:
    """The Makefile's variables (unexpanded) and its rules: target -> (prerequisites, recipe lines)."""
    variables: dict[str, str] = {}
    rules: dict[str, tuple[list[str], list[str]]] = {}
    current: list[str] | None = None
    lines = text.replace("\\\n", " ").splitlines()
    for line in lines:
        if line.startswith("\t") and current is not None:
            for target in current:
                rules[target][1].append(line.strip())
            continue
        line = re.sub(r"(?<!\\)#.*", "", line).rstrip()
        if not line:
            continue
        assignment = re.match(r"^([A-Za-z_][\w]*)\s*(\?=|:=|=)\s*(.*)$", line)
        if assignment:
            variables.setdefault(assignment[1], assignment[3])
            current = None
            continue
        rule = re.match(r"^([^:=]+):(?!=)\s*(.*)$", line)
        if rule:
            current = rule[1].split()
            for target in current:
                rules[target] = (rule[2].split(), [])
        else:
            current = None
    return variables, rules


def make_expand(text: str, variables: dict[str, str], overrides: dict[str, str]) -> str:
    for _ in range(10):
        text = re.sub(r"\$\((\w+)\)", lambda m: overrides.get(m[1], variables.get(m[1], "")), text)
    return text


def recipe_lines(target: str, variables, rules, overrides) -> list[str]:
    """The recipe lines `make target` runs, its prerequisites' first, expanded."""
    names = {make_expand(t, variables, overrides): t for t in rules}
    seen, lines = set(), []

    def visit(name: str) -> None:
        if name in seen or name not in names:
            return
        seen.add(name)
        prerequisites, recipe = rules[names[name]]
        for prerequisite in prerequisites:
            visit(make_expand(prerequisite, variables, overrides))
        lines.extend(make_expand(line, variables, overrides) for line in recipe)

    visit(target)
    return lines


# --- The checks ------------------------------------------------------------------------------------

MAKE_VARIABLES, MAKE_RULES = makefile_rules(MAKEFILE.read_text())
IMAGE = read_image(parse_dockerfile(DOCKERFILE.read_text()))


def build_command() -> list[str]:
    """`make docker`'s `docker build` arguments."""
    for line in MAKE_RULES["docker"][1]:
        words = shlex.split(line)
        if words[:2] == ["docker", "build"]:
            return words
    raise AssertionError("make docker runs no docker build")


def context_dir() -> Path:
    return (ROOT / build_command()[-1]).resolve()


def image_venv() -> str:
    assert "VENV" in IMAGE.env, "the Dockerfile sets no ENV VENV: `make test` in the image would use ./.venv"
    return IMAGE.env["VENV"]


def install_lines() -> list[str]:
    """The image's RUN commands, `make install` replaced by what the Makefile runs for it."""
    lines = []
    for run in IMAGE.runs:
        for command in re.split(r"&&|;|\|\|", run):
            words = command.split()
            if words[:1] == ["make"] and "install" in words[1:]:
                lines.extend(recipe_lines("install", MAKE_VARIABLES, MAKE_RULES, {"VENV": image_venv()}))
            else:
                lines.append(command.strip())
    return lines


def scripts_run(lines: list[str]) -> list[tuple[str, list[str]]]:
    """(script, its arguments) for each install script the lines run, in order."""
    found = []
    for line in lines:
        for match in SCRIPT.finditer(line):
            rest = shlex.split(line[match.end():].split("&&")[0].split(";")[0])
            found.append((match[0], [word.strip('"') for word in rest]))
    return found


def test_make_docker_builds_this_dockerfile_from_the_repository():
    words = build_command()
    assert words[words.index("-f") + 1] == "docker/Dockerfile"
    assert context_dir() == ROOT


def test_every_copy_source_is_in_the_build_context():
    assert IMAGE.copies, "the Dockerfile copies nothing"
    for copy in IMAGE.copies:
        for source in copy.sources:
            matches = list(context_dir().glob(source)) if any(c in source for c in "*?[") else [context_dir() / source]
            assert matches and all(m.exists() for m in matches), \
                f"docker/Dockerfile:{copy.line}: COPY {source}: no such file or directory in the build context"
            assert all(context_dir() in (m.resolve(), *m.resolve().parents) for m in matches), source


def paths_the_tests_open() -> set[str]:
    """Top-level paths that test files open relative to the repository (ROOT / "docs", ...)."""
    pattern = re.compile(r"(?:ROOT|parents\[1\]|parent\.parent)\s*/\s*\"([^\"/]+)\"")
    return {name for path in (ROOT / "tests").glob("*.py") for name in pattern.findall(path.read_text())}


def test_the_image_has_what_make_test_needs_where_make_test_looks():
    """Beside the Makefile in the WORKDIR, at the same relative places as in the repository."""
    needed = {"Makefile", "pyproject.toml", "src", "tests", "README.md"}  # README.md: pyproject's readme
    needed |= {p for line in recipe_lines("test", MAKE_VARIABLES, MAKE_RULES, {}) for p in SCRIPT.findall(line)}
    needed |= set(MAKE_RULES["$(STAMP)"][0]) | {MAKE_VARIABLES["RKT_DIR"]}
    needed |= paths_the_tests_open()
    assert {"docs", "docker", "scripts"} <= needed  # the tests' own reads are found
    missing = {path for path in needed if image_place(IMAGE, path) != IMAGE.workdir / path}
    assert not missing, f"the image lacks {sorted(missing)} at {IMAGE.workdir}/ (where make test looks)"


def test_no_dockerignore_leaves_out_what_is_copied():
    for ignore in (context_dir() / ".dockerignore", DOCKERFILE.with_name(DOCKERFILE.name + ".dockerignore")):
        if ignore.exists():
            patterns = [p.strip() for p in ignore.read_text().splitlines() if p.strip() and p[0] not in "#!"]
            for copy in IMAGE.copies:
                for source in copy.sources:
                    assert not any(fnmatch.fnmatch(source.rstrip("/"), p.rstrip("/")) for p in patterns), source


def test_symlinks_that_copy_carries_point_at_copied_paths():
    """COPY keeps a symlink inside a copied directory as a link, so its target must be in the image at
    the place the link names (src/plans_py/configs -> ../../configs needs configs/ beside src/)."""
    links = []
    for copy in IMAGE.copies:
        for source in copy.sources:
            for directory, dirnames, filenames in os.walk(context_dir() / source):
                for name in dirnames + filenames:
                    path = Path(directory) / name
                    if path.is_symlink():
                        links.append(path.relative_to(context_dir()).as_posix())
    assert "src/plans_py/configs" in links  # the walk sees the link the package data relies on
    for link in links:
        target = os.readlink(context_dir() / link)
        assert not os.path.isabs(target), f"{link} -> {target}: an absolute link points outside the image's copy"
        in_repo = os.path.normpath(os.path.join(os.path.dirname(link), target))
        place = image_place(IMAGE, link)
        in_image = PurePosixPath(os.path.normpath(os.path.join(os.path.dirname(str(place)), target)))
        assert image_place(IMAGE, in_repo) == in_image, \
            f"{link} -> {target}: the image has no copy of {in_repo} at {in_image}"


def test_the_image_runs_the_makefiles_install_scripts():
    wanted = [script for script, _ in scripts_run(recipe_lines("install", MAKE_VARIABLES, MAKE_RULES, {}))]
    assert "scripts/install.sh" in wanted  # the reading of the Makefile works
    run = scripts_run(install_lines())
    assert set(wanted) <= {script for script, _ in run}, f"the image does not run {wanted}"
    assert all((ROOT / script).is_file() for script, _ in run)


def test_an_image_with_racket_installs_rosette_with_the_wheels_z3():
    """install-rosette.sh links the z3-solver wheel's z3 for Rosette; it needs install.sh's venv."""
    installs_racket = any(re.search(r"apt-get install[^&;]*\bracket\b", run) or "raco pkg install" in run
                          for run in IMAGE.runs)
    if not installs_racket:
        pytest.skip("this Dockerfile installs no Racket")
    run = scripts_run(install_lines())
    order = [script for script, _ in run]
    assert "scripts/install-rosette.sh" in order, "the image installs Racket but not scripts/install-rosette.sh"
    assert order.index("scripts/install.sh") < order.index("scripts/install-rosette.sh")
    venvs = {script: (arguments or [".venv"])[0] for script, arguments in run}
    assert venvs["scripts/install.sh"] == venvs["scripts/install-rosette.sh"] == image_venv()


def test_make_test_in_the_image_uses_the_installed_venv():
    """make's VENV is the venv the image installed, stamped as `make install` stamps it: `make test`
    then runs the tests instead of creating ./.venv again (with no network in the container)."""
    venv = image_venv()
    stamp = make_expand(MAKE_VARIABLES["STAMP"], MAKE_VARIABLES, {"VENV": venv})
    lines = install_lines()
    assert any(line.split()[:2] == ["touch", stamp] for line in lines), f"nothing makes {stamp}"
    assert any(script == "scripts/install.sh" and (arguments or [".venv"])[0] == venv
               for script, arguments in scripts_run(lines))
    assert f"{venv}/bin" in IMAGE.env.get("PATH", "").split(":")


def test_docker_run_image_make_test_runs_make():
    assert IMAGE.entrypoint is None, "an ENTRYPOINT would turn `docker run IMAGE make test` into its argument"
    assert IMAGE.cmd is not None
    assert image_place(IMAGE, "Makefile") == IMAGE.workdir / "Makefile"
    assert any(re.search(r"apt-get install[^&;]*\bmake\b", run) for run in IMAGE.runs), "the image has no make"


def test_the_base_image_has_the_python_pyproject_asks_for():
    requires = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["requires-python"]
    minimum = tuple(int(n) for n in re.fullmatch(r">=\s*(\d+)\.(\d+)", requires).groups())
    tag = re.match(r"python:(\d+)\.(\d+)", IMAGE.base)
    assert tag, f"the base image {IMAGE.base} is not python:X.Y"
    assert (int(tag[1]), int(tag[2])) >= minimum


def test_documented_build_args_exist():
    documented = {name for doc in [ROOT / "README.md", *(ROOT / "docs").glob("*.md")]
                  for name in re.findall(r"--build-arg\s+(\w+)=", doc.read_text())}
    assert documented, "no document says how to pass a build arg"
    assert documented <= set(IMAGE.args), f"documented but not in the Dockerfile: {documented - set(IMAGE.args)}"


@pytest.mark.skipif(shutil.which("sh") is None, reason="needs sh")
def test_every_run_is_valid_shell():
    for run in IMAGE.runs:
        result = subprocess.run(["sh", "-n", "-c", run], capture_output=True, text=True)
        assert result.returncode == 0, f"{run}\n{result.stderr}"


# --- The parsers -----------------------------------------------------------------------------------

def test_the_parser_joins_continuations_and_drops_comments():
    text = """# a comment
FROM python:3.11-slim AS build
FROM python:3.11-slim
RUN apt-get update \\
    # a comment inside the continuation
    && apt-get install -y make

WORKDIR /work
ENV A=1 B="two words"
ENV C $A/c
COPY a b ./
COPY --chown=1:1 src ./src
COPY --from=build /x /y
ADD ["data", "/data/"]
CMD ["plans", "--help"]
"""
    instructions = parse_dockerfile(text)
    assert [i.keyword for i in instructions] == ["FROM", "FROM", "RUN", "WORKDIR", "ENV", "ENV", "COPY", "COPY",
                                                 "COPY", "ADD", "CMD"]
    assert instructions[2].args == "apt-get update && apt-get install -y make" and instructions[2].line == 4
    image = read_image(instructions)
    assert image.base == "python:3.11-slim" and image.workdir == PurePosixPath("/work")
    assert image.env == {"A": "1", "B": "two words", "C": "1/c"}
    assert [(c.sources, str(c.dest), c.directory) for c in image.copies] == [
        (["a", "b"], "/work", True), (["src"], "/work/src", False), (["data"], "/data", True)]
    assert image.cmd.exec_form() == ["plans", "--help"] and image.entrypoint is None
    with pytest.raises(ValueError):
        parse_dockerfile("FROM x\nRUN a \\\n")


def test_the_makefile_reader():
    variables, rules = makefile_rules("V ?= .venv\nS := $(V)/.s\n$(S): a b\n\tdo $(V)\n\ttouch $(S)\n\nall: $(S)\n")
    assert recipe_lines("all", variables, rules, {"VENV": "x", "V": "/v"}) == ["do /v", "touch /v/.s"]
