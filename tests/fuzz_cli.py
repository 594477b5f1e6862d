"""Fuzz the `plans` commands with damaged inputs: byte flips, truncations and field edits of a tiny Karel
dataset, its specs, solutions, results, prior and checkpoint.

    python tests/fuzz_cli.py --cases 2000 [--workers 2] [--seed 0] [--work DIR]     (`make fuzz`)

Every case copies the pristine inputs, damages one file and runs one command on it. The command must end
with rc 0 and an output that its reader accepts, or with one error line; a traceback (an exception the CLI
would not show as one line), a crash of the process (a segfault), a hang of more than `--hang-s` seconds,
or more than `--memory-gb` of resident memory is a bad outcome. The cases are a function of (seed,
index), so a bad case is rerun alone with `--only INDEX`.

Cases run in driver processes, many per process (a fresh interpreter per case would cost more than the
case: torch's import alone takes seconds), each under an address-space limit. The parent watches them: a
driver that dies or falls silent has its case recorded as bad and is replaced.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import resource
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

# The kinds of damage and of target file, and the commands run on each target. {ds} and the like are the
# case's copies of the inputs; {out} is a fresh output path.
DAMAGES = ("flip", "truncate", "field")
COMMANDS: dict[str, list[tuple[str, ...]]] = {
    "dataset": [
        ("show", "{ds}", "0"),
        ("show", "{ds}", "1", "--out", "{out}.png"),
        ("infer", "{ds}", "--oracle", "--k", "3", "--out", "{out}.h5"),
        ("prior", "{ds}", "--out", "{out}.json"),
        ("evaluate", "{ds}", "{sol}", "--out", "{out}.json"),
        ("infer", "{ds}", "{run}", "--k", "3", "--out", "{out}.h5"),
        ("train", "{ds}", "--config", "{train_toml}", "--out", "{out}"),
    ],
    "specs": [
        ("solve", "{specs}", "--backend", "z3", "--timeout", "5", "--out", "{out}.jsonl"),
        ("solve", "{specs}", "--backend", "z3", "--timeout", "5", "--filter", "dynamic", "--out", "{out}.jsonl"),
        ("solve", "{specs}", "--backend", "z3", "--timeout", "5", "--filter", "static", "--out", "{out}.jsonl"),
        ("solve", "{specs}", "--backend", "z3", "--timeout", "5", "--profile", "plans-py", "--choose", "prior",
         "--prior", "{prior}", "--out", "{out}.jsonl"),
    ],
    "solutions": [("evaluate", "{ds}", "{sol}", "--out", "{out}.json")],
    "meta": [("evaluate", "{ds}", "{sol}", "--out", "{out}.json")],
    "results": [("compare", "{results}", "{results}"), ("compare", "--paired", "{results}", "{results}")],
    "prior": [("solve", "{specs}", "--backend", "z3", "--timeout", "5", "--profile", "plans-py", "--choose",
               "prior", "--prior", "{prior}", "--out", "{out}.jsonl")],
    "checkpoint": [
        ("infer", "{ds}", "{run}", "--k", "3", "--out", "{out}.h5"),
        ("train", "{ds}", "--config", "{train_toml}", "--out", "{run}", "--steps", "3"),
    ],
}
TARGETS = {"dataset": "ds/data.hdf5", "specs": "specs.h5", "solutions": "solutions.jsonl",
           "meta": "solutions.jsonl.meta.json", "results": "results.json", "prior": "prior.json",
           "checkpoint": "run/checkpoint.pt"}
TRAIN_TOML = """[train]
arch = "aligned"
steps = 2
batch_size = 2
k = 3
checkpoint_every = 1
log_every = 1
eval_every = 2
eval_programs = 2
"""


@dataclass(frozen=True)
class Case:
    index: int
    target: str
    damage: str
    command: tuple[str, ...]


def case_of(seed: int, index: int) -> Case:
    rng = random.Random(f"{seed}:{index}")
    target = rng.choice(sorted(COMMANDS))
    return Case(index, target, rng.choice(DAMAGES), rng.choice(COMMANDS[target]))


# -- the pristine inputs ------------------------------------------------------------------------------------


def make_inputs(base: Path) -> None:
    """A tiny Karel dataset and everything made from it, by the real commands."""
    from click.testing import CliRunner

    from plans_py.cli import cli

    def run(*args: object) -> None:
        result = CliRunner().invoke(cli, [str(a) for a in args])
        if result.exit_code != 0:
            raise RuntimeError(f"making the fuzz inputs: plans {' '.join(map(str, args))} failed:\n{result.output}")

    base.mkdir(parents=True, exist_ok=True)
    (base / "train.toml").write_text(TRAIN_TOML)
    run("generate", "karel", base / "ds", "--num-train", 4, "--num-test", 3, "--num-val", 2)
    run("infer", base / "ds", "--oracle", "--k", 3, "--out", base / "specs.h5")
    run("prior", base / "ds", "--out", base / "prior.json")
    run("solve", base / "specs.h5", "--backend", "z3", "--out", base / "solutions.jsonl")
    run("evaluate", base / "ds", base / "solutions.jsonl", "--out", base / "results.json")
    run("train", base / "ds", "--config", base / "train.toml", "--out", base / "run")


# -- damage ---------------------------------------------------------------------------------------------------


def flip(path: Path, rng: random.Random) -> str:
    data = bytearray(path.read_bytes())
    count = rng.choice((1, 1, 2, 4, 16, 64))
    for _ in range(count):
        at = rng.randrange(len(data))
        data[at] ^= 1 << rng.randrange(8)
    path.write_bytes(bytes(data))
    return f"{count} bit flips"


def truncate(path: Path, rng: random.Random) -> str:
    size = path.stat().st_size
    keep = rng.choice((0, 1, rng.randrange(size), rng.randrange(size), size - 1))
    with path.open("r+b") as handle:
        handle.truncate(keep)
    return f"truncated to {keep} of {size} bytes"


def garbage_value(rng: random.Random):
    """A JSON value of a random kind, including ones no field should hold."""
    long_program = "DEF run m( " + "move " * rng.choice((60, 20_000, 2_000_000)) + "m)"
    return rng.choice([None, True, -1, 0, 2**63, 10**400 // 10**399, 1e308, float("nan"), float("inf"), "",
                       "x" * 10_000, [], {}, [1, "a"], {"a": 1}, "DEF run m( move m)", long_program, "doom3"])


def edit_json_document(path: Path, rng: random.Random) -> str:
    text = path.read_text()
    lines = text.splitlines()
    at = rng.randrange(len(lines)) if path.suffix == ".jsonl" else None
    value = json.loads(lines[at] if at is not None else text)
    keys: list[tuple] = []

    def walk(node, trail: tuple) -> None:
        if isinstance(node, dict):
            for key, child in node.items():
                keys.append((*trail, key))
                walk(child, (*trail, key))
        elif isinstance(node, list):
            for i, child in enumerate(node[:20]):
                keys.append((*trail, i))
                walk(child, (*trail, i))

    walk(value, ())
    if not keys:
        value, what = garbage_value(rng), "whole document replaced"
    else:
        trail = rng.choice(keys)
        parent = value
        for key in trail[:-1]:
            parent = parent[key]
        if rng.random() < 0.3 and isinstance(parent, dict):
            del parent[trail[-1]]
            what = f"field {'.'.join(map(str, trail))} deleted"
        else:
            parent[trail[-1]] = garbage_value(rng)
            what = f"field {'.'.join(map(str, trail))} edited"
    dumped = json.dumps(value)
    if at is not None:
        lines[at] = dumped
        path.write_text("\n".join(lines) + "\n")
    else:
        path.write_text(dumped)
    return what


def garbage_array(rng: random.Random, like):
    import numpy as np

    shape, dtype = like.shape, like.dtype
    choice = rng.randrange(6)
    if choice == 0:
        return np.zeros((0,), dtype=dtype)
    if choice == 1:
        return np.array(["garbage"], dtype="S7")
    if choice == 2 and dtype.kind == "f":
        return np.full(shape, rng.choice((np.nan, np.inf, -1.0, 2.0)), dtype=dtype)
    if dtype.kind in "iu":
        info = np.iinfo(dtype)
        return np.full(shape, rng.choice((info.min, info.max, -1, 0)), dtype=dtype)
    if dtype.kind == "b":
        return np.ones((rng.randrange(1, 5),) * max(1, len(shape)), dtype=bool)
    return np.random.default_rng(rng.randrange(1 << 30)).random(shape if shape else (3,)).astype(dtype, copy=False)


def edit_hdf5(path: Path, rng: random.Random) -> str:
    import h5py
    import numpy as np

    with h5py.File(path, "a") as f:
        places: list[tuple[str, str | None]] = [("/", name) for name in f.attrs]
        f.visititems(lambda name, obj: places.extend(
            [(name, None)] + [(name, attr) for attr in obj.attrs]))
        name, attr = rng.choice(places)
        if attr is not None:
            holder = f[name] if name != "/" else f
            if rng.random() < 0.3:
                del holder.attrs[attr]
                return f"attribute {name}@{attr} deleted"
            holder.attrs[attr] = rng.choice([-1, 2**31 - 1, 32767, np.nan, "doom3", "", np.zeros(3)])
            return f"attribute {name}@{attr} edited"
        item = f[name]
        if isinstance(item, h5py.Group) or rng.random() < 0.3:
            del f[name]
            return f"{name} deleted"
        replacement = garbage_array(rng, item)
        del f[name]
        f.create_dataset(name, data=replacement)
        return f"{name} replaced by {replacement.dtype}{replacement.shape}"


def edit_checkpoint(path: Path, rng: random.Random) -> str:
    import torch

    state = torch.load(path, weights_only=True)
    places = [(key,) for key in state] + [("config", key) for key in state["config"]] + \
        [("shapes", key) for key in state["shapes"]] + [("model", key) for key in list(state["model"])[:10]]
    trail = rng.choice(places)
    parent = state
    for key in trail[:-1]:
        parent = parent[key]
    if rng.random() < 0.3:
        del parent[trail[-1]]
        what = "deleted"
    else:
        old = parent[trail[-1]]
        if isinstance(old, torch.Tensor) and rng.random() < 0.5:
            parent[trail[-1]] = torch.zeros(tuple(s + 1 for s in old.shape) or (2,))
        else:
            value = garbage_value(rng)
            parent[trail[-1]] = value if not isinstance(value, str) or len(value) < 100 else value[:100]
        what = "edited"
    torch.save(state, path)
    return f"field {'.'.join(map(str, trail))} {what}"


def damage(case: Case, root: Path, rng: random.Random) -> str:
    path = root / TARGETS[case.target]
    if case.damage == "flip":
        return flip(path, rng)
    if case.damage == "truncate":
        return truncate(path, rng)
    if case.target in ("dataset", "specs"):
        return edit_hdf5(path, rng)
    if case.target == "checkpoint":
        return edit_checkpoint(path, rng)
    return edit_json_document(path, rng)


# -- judging an outcome ------------------------------------------------------------------------------------


class Hang(BaseException):
    """Raised by the alarm: not an Exception, so no handler of the code under test swallows it."""


def output_is_valid(command: str, out: Path) -> str | None:
    """None if the command's output `out` (when it writes one) is read back by its reader, else why not."""
    from plans_py.formats.prior import read_prior
    from plans_py.formats.results import read_results
    from plans_py.formats.solutions import read_solutions
    from plans_py.formats.specs import Specs
    from plans_py.neural.checkpoint import load_checkpoint

    readers = {"infer": lambda p: list(Specs(p)), "prior": read_prior, "solve": read_solutions,
               "evaluate": read_results, "train": load_checkpoint, "show": lambda p: p.read_bytes()[:8]}
    if command not in readers or out is None:
        return None
    if not out.exists():
        return f"rc 0 but no output {out.name}"
    try:
        readers[command](out)
    except Exception as error:  # any failure to read our own output is a bad outcome
        return f"rc 0 but its output does not read back: {type(error).__name__}: {error}"
    return None


def judge(result, command: str, out: Path | None) -> tuple[str, str]:
    """("ok" | "refused" | "bad", detail) for a CliRunner result."""
    import click

    from plans_py.cli.common import USER_ERRORS

    error = result.exception
    if result.exit_code == 0 and error is None:
        invalid = output_is_valid(command, out)
        return ("bad", invalid) if invalid else ("ok", "")
    if isinstance(error, SystemExit) or error is None:
        return "refused", result.output.strip().splitlines()[-1] if result.output.strip() else ""
    if isinstance(error, click.ClickException | click.exceptions.Exit):
        return "refused", error.format_message()
    if isinstance(error, USER_ERRORS):
        message = str(error)
        if "\n" in message.strip() or not message.strip():
            return "bad", f"error of {len(message.splitlines())} lines: {type(error).__name__}: {message[:300]!r}"
        return "refused", message
    return "bad", f"traceback: {type(error).__name__}: {str(error)[:300]}"


def run_case(case: Case, base: Path, seed: int, work: Path, hang_s: float, memory_kb: int) -> dict:
    from click.testing import CliRunner

    from plans_py.cli import cli

    rng = random.Random(f"damage:{seed}:{case.index}")
    root = Path(tempfile.mkdtemp(prefix=f"case{case.index}.", dir=work))
    try:
        shutil.copytree(base, root, dirs_exist_ok=True)
        what = damage(case, root, rng)
        names = {"ds": root / "ds", "sol": root / "solutions.jsonl", "run": root / "run", "specs": root / "specs.h5",
                 "prior": root / "prior.json", "results": root / "results.json", "train_toml": root / "train.toml",
                 "out": root / "out"}
        args = [part.format(**names) for part in case.command]
        out = Path(args[args.index("--out") + 1]) if "--out" in args else None
        started = time.perf_counter()
        signal.alarm(int(hang_s))
        try:
            result = CliRunner().invoke(cli, args)
            outcome, detail = judge(result, case.command[0], out)
        except Hang:
            outcome, detail = "bad", f"hang: no answer in {hang_s:g} s"
        finally:
            signal.alarm(0)
        seconds = time.perf_counter() - started
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        if peak > memory_kb:
            outcome, detail = "bad", f"memory: resident peak {peak / 2**20:.2f} GB ({detail})"
        return {"index": case.index, "target": case.target, "damage": what, "command": " ".join(case.command),
                "outcome": outcome, "detail": detail, "seconds": round(seconds, 3)}
    finally:
        shutil.rmtree(root, ignore_errors=True)


def plant(failure: str, memory_gb: float) -> None:
    """The harness's own test (tests/test_reliability_fuzz.py): fail in a way each case must be judged for."""
    if failure == "crash":
        os.kill(os.getpid(), signal.SIGSEGV)
    if failure == "hang":
        signal.signal(signal.SIGALRM, signal.SIG_IGN)  # a hang the alarm cannot end, as in C code
        time.sleep(3600)
    if failure == "memory":
        global _BALLAST
        _BALLAST = bytearray(int(memory_gb * 1.2 * 2**30))


_BALLAST: bytearray | None = None


def driver(args: argparse.Namespace) -> None:
    """Run the cases named on stdin, one index a line, answering one JSON line each on stdout. The parent
    sends the next index only after reading the answer, so at most one line is ever pending: a second
    one could sit in the parent's read buffer, where select() does not see it."""
    def on_alarm(signum, frame):
        raise Hang

    signal.signal(signal.SIGALRM, on_alarm)
    limit = int(args.memory_gb * 1.5 * 2**30) + (1 << 30)  # address space: torch maps more than it touches
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    base, work = Path(args.base), Path(args.work)
    out = sys.stdout
    sys.stdout = sys.stderr  # what the commands print must not mix with the answers
    for line in sys.stdin:
        index = int(line)
        if args.plant:
            plant(args.plant, args.memory_gb)
        answer = run_case(case_of(args.seed, index), base, args.seed, work, args.hang_s, int(args.memory_gb * 2**20))
        out.write("done " + json.dumps(answer) + "\n")
        out.flush()
        if answer["detail"].startswith("memory"):
            return  # the resident peak only grows: a fresh driver judges the next case


# -- the parent: drivers, watchdog, summary ------------------------------------------------------------


class Driver:
    def __init__(self, args: argparse.Namespace, base: Path, work: Path) -> None:
        command = [sys.executable, __file__, "--driver", "--base", str(base), "--work", str(work), "--seed",
                   str(args.seed), "--hang-s", str(args.hang_s), "--memory-gb", str(args.memory_gb)]
        if args.plant:
            command += ["--plant", args.plant]
        self.process = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                        stderr=subprocess.DEVNULL, text=True, bufsize=1, start_new_session=True)
        self.case: int | None = None
        self.since = time.monotonic()

    def send(self, index: int) -> None:
        self.case, self.since = index, time.monotonic()
        self.process.stdin.write(f"{index}\n")
        self.process.stdin.flush()

    def kill(self) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.process.pid, signal.SIGKILL)
        self.process.wait()


def fuzz(args: argparse.Namespace) -> int:
    work = Path(args.work or tempfile.mkdtemp(prefix="plans-fuzz."))
    base = work / "inputs"
    if not (base / "run" / "checkpoint.pt").exists():
        make_inputs(base)
    indices = [args.only] if args.only is not None else list(range(args.start, args.start + args.cases))
    pending = list(reversed(indices))
    drivers = [Driver(args, base, work) for _ in range(max(1, min(args.workers, len(indices), os.cpu_count() or 1)))]
    records: list[dict] = []
    log = open(args.log, "w") if args.log else None  # noqa: SIM115 - closed below
    try:
        for d in drivers:
            if pending:
                d.send(pending.pop())
        while any(d.case is not None for d in drivers):
            busy = [d for d in drivers if d.case is not None]
            ready, _, _ = select.select([d.process.stdout for d in busy], [], [], 1.0)
            for d in busy:
                line = d.process.stdout.readline() if d.process.stdout in ready else None
                dead = line == ""
                silent = time.monotonic() - d.since > args.hang_s * 1.5 + 5
                if line and line.startswith("done "):
                    records.append(json.loads(line[5:]))
                    if records[-1]["detail"].startswith("memory"):
                        d.kill()
                        d.__init__(args, base, work)
                elif dead or silent:
                    case = case_of(args.seed, d.case)
                    status = d.process.poll()
                    why = "hang: the driver stopped answering" if silent and not dead else \
                        f"crash: the process died (rc {status if status is not None else 'unknown'})"
                    records.append({"index": d.case, "target": case.target, "damage": case.damage,
                                    "command": " ".join(case.command), "outcome": "bad", "detail": why})
                    d.kill()
                    d.__init__(args, base, work)
                else:
                    continue
                if log:
                    log.write(json.dumps(records[-1]) + "\n")
                    log.flush()
                d.case = None
                if pending:
                    d.send(pending.pop())
            done = len(records)
            if done and done % 100 == 0 and not args.quiet:
                print(f"fuzz: {done}/{len(indices)} cases", file=sys.stderr, flush=True)
    finally:
        for d in drivers:
            d.kill()
        if log:
            log.close()
        if not args.work:
            shutil.rmtree(work, ignore_errors=True)
    return report(records)


def report(records: list[dict]) -> int:
    outcomes = Counter(r["outcome"] for r in records)
    by_target = Counter((r["target"], r["outcome"]) for r in records)
    print(f"fuzz: {len(records)} cases: {outcomes['ok']} ok (rc 0, valid output), {outcomes['refused']} refused "
          f"with one line, {outcomes['bad']} bad")
    for target in sorted(TARGETS):
        counts = {o: by_target[(target, o)] for o in ("ok", "refused", "bad")}
        print(f"  {target:10s} " + "  ".join(f"{o} {n}" for o, n in counts.items()))
    for r in sorted((r for r in records if r["outcome"] == "bad"), key=lambda r: r["index"]):
        print(f"BAD case {r['index']}: {r['target']} {r['damage']}: plans {r['command']}: {r['detail']}")
    return 1 if outcomes["bad"] else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=2000)
    parser.add_argument("--start", type=int, default=0, help="First case index.")
    parser.add_argument("--only", type=int, help="Rerun this one case.")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2, help="Driver processes (capped at the CPU count).")
    parser.add_argument("--hang-s", type=float, default=60.0)
    parser.add_argument("--memory-gb", type=float, default=2.0)
    parser.add_argument("--work", help="Working directory (kept; default a temporary one, removed).")
    parser.add_argument("--log", help="Write every case's record here (JSON lines).")
    parser.add_argument("--quiet", action="store_true")
    parser.add_argument("--driver", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--base", help=argparse.SUPPRESS)
    parser.add_argument("--plant", choices=("crash", "hang", "memory"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.cases < 1 or args.hang_s < 1 or args.memory_gb <= 0:
        parser.error("--cases, --hang-s and --memory-gb must be positive")
    if args.driver:
        driver(args)
        return 0
    return fuzz(args)


if __name__ == "__main__":
    sys.exit(main())
