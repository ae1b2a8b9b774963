"""Run every command and Python example of the README, in order, as shown.

A new user's first hour is the README: this script is that hour, done by a machine, so
that no command the README shows can stop working unnoticed (``tests/test_readme.py``
runs it in ``make test``).

It reads the fenced code blocks of ``README.md``:

- in a shell block (```` ```sh ```` or a bare ```` ``` ````), every line that starts
  with ``robomem`` (continuation lines joined, ``# comments`` dropped) is run as a
  command (split like a shell would, ``*`` patterns expanded, no shell involved);
  other lines (``make demo``, ``make test``) are the quick start and are not run;
- every ```` ```python ```` block is run, all of them in one namespace, in order.

Everything runs in a scratch folder that holds ``examples`` (a link to this project's
``examples/``), so the README's relative paths work and nothing is written into the
project; each command's standard output is kept there in ``walkthrough-output/NN.out``
(step NN). A command or block that fails stops the walk-through with its output, the
README line it came from, and exit status 1.

Usage::

    python examples/readme_walkthrough.py            # run it all (about a minute)
    python examples/readme_walkthrough.py --list     # only print what it would run
    python examples/readme_walkthrough.py --keep DIR # keep the scratch folder in DIR
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import shlex
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
FENCE = re.compile(r"^```(\w*)\s*$")


@dataclass(frozen=True)
class Step:
    """One thing the README shows: a command (``kind == "command"``) or a Python block."""

    kind: str
    line: int  # where it starts in README.md, 1-based
    text: str


def steps(readme: Path = README) -> list[Step]:
    """The commands and Python blocks of ``readme``, in order."""
    found: list[Step] = []
    lines = readme.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        fence = FENCE.match(lines[i])
        if not fence:
            i += 1
            continue
        language, start = fence.group(1), i + 1
        end = start
        while end < len(lines) and not lines[end].startswith("```"):
            end += 1
        if end == len(lines):
            raise SystemExit(f"{readme}:{i + 1}: a code block that is never closed")
        block = lines[start:end]
        if language == "python":
            found.append(Step("python", start + 1, "\n".join(block) + "\n"))
        elif language in ("", "sh", "bash", "console"):
            found.extend(_commands(block, start + 1))
        i = end + 1
    return found


def _commands(block: list[str], first_line: int) -> Iterator[Step]:
    k = 0
    while k < len(block):
        line, at = block[k], first_line + k
        while line.rstrip().endswith("\\") and k + 1 < len(block):
            k += 1
            line = line.rstrip()[:-1].rstrip() + " " + block[k].strip()
        k += 1
        if line.strip().startswith("robomem"):
            yield Step("command", at, line.strip())


def _argv(command: str, cwd: Path) -> list[str]:
    words = shlex.split(command, comments=True)
    argv: list[str] = []
    for word in words[1:]:
        if any(c in word for c in "*?["):
            matches = sorted(str(p.relative_to(cwd)) for p in cwd.glob(word))
            if not matches:
                raise SystemExit(f"{word!r} matches no file (in {cwd})")
            argv.extend(matches)
        else:
            argv.append(word)
    # The `robomem` command installed beside the Python running this script (.venv/bin).
    script = Path(sys.executable).with_name("robomem")
    if not script.is_file():
        raise SystemExit(f"no robomem command beside {sys.executable}: run `make sync` first")
    return [str(script), *argv]


def run(work: Path, *, echo: bool = True) -> int:
    """Run every step in ``work``; the number of steps run, or SystemExit on a failure."""
    (work / "examples").symlink_to(ROOT / "examples", target_is_directory=True)
    log = work / "walkthrough-output"  # each command's stdout, NN.out for step NN
    log.mkdir()
    namespace: dict[str, object] = {"__name__": "__readme__"}
    todo = steps()
    for n, step in enumerate(todo, 1):
        where = f"README.md:{step.line}"
        t0 = time.perf_counter()
        if step.kind == "command":
            if echo:
                print(f"[{n}/{len(todo)}] {where}: {step.text}", flush=True)
            done = subprocess.run(  # argv from our own README, no shell
                _argv(step.text, work), cwd=work, capture_output=True, text=True, check=False
            )
            (log / f"{n:02d}.out").write_text(done.stdout, encoding="utf-8")
            if done.returncode != 0:
                sys.stderr.write(done.stdout[-4000:] + done.stderr[-4000:])
                raise SystemExit(f"{where}: `{step.text}` exited with {done.returncode}")
        else:
            if echo:
                print(f"[{n}/{len(todo)}] {where}: Python block", flush=True)
            with _inside(work):
                try:
                    exec(compile(step.text, where, "exec"), namespace)  # noqa: S102 - the README's own code
                except Exception as exc:
                    raise SystemExit(f"{where}: the Python block raised {exc!r}") from exc
        if echo:
            print(f"    ok, {time.perf_counter() - t0:.1f} s", flush=True)
    return len(todo)


@contextlib.contextmanager
def _inside(folder: Path) -> Iterator[None]:
    before = Path.cwd()
    os.chdir(folder)
    try:
        yield
    finally:
        os.chdir(before)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--list", action="store_true", help="print the steps, run nothing")
    parser.add_argument("--keep", type=Path, help="work in this new folder and keep it")
    args = parser.parse_args(argv)
    if args.list:
        for step in steps():
            print(f"README.md:{step.line}: {step.kind}: {step.text.splitlines()[0]}")
        return 0
    t0 = time.perf_counter()
    if args.keep is not None:
        args.keep.mkdir(parents=True)
        count = run(args.keep.resolve())
    else:
        with tempfile.TemporaryDirectory(prefix="robomem-readme-") as work:
            count = run(Path(work))
    print(f"the README's {count} steps ran as shown, in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
