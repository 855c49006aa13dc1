"""The README is a user's page: short, and every command in it runs as written.

Each shell command of the README's `sh` blocks is checked: `build/bin/ecoat`
commands by their subcommand's `--help`, which must exist and name every
option the README passes; `./run` commands by `run`'s own list; the batch's
`python -m ecoat.batch` by its `--help`.
"""

from __future__ import annotations

import re
import shlex
import subprocess

from batchrun import run_batch
from conftest import ECOAT, ROOT

README = ROOT / "README.md"
MAX_LINES = 300  # the bound for a user's page


def commands() -> list[str]:
    """The README's shell commands, continuation lines joined, comments dropped."""
    text = README.read_text(encoding="utf-8")
    found = []
    for block in re.findall(r"```sh\n(.*?)```", text, flags=re.S):
        joined = re.sub(r"\\\n\s*", " ", block)
        for line in joined.splitlines():
            line = line.split("  #")[0].strip()
            if line and not line.startswith("#"):
                found.append(line)
    return found


def options_of(words: list[str]) -> list[str]:
    return [w.split("=")[0] for w in words if w.startswith("--")]


def test_the_readme_is_a_short_users_page():
    lines = README.read_text(encoding="utf-8").count("\n")
    assert lines <= MAX_LINES, f"README.md has {lines} lines, more than {MAX_LINES}"
    assert len(commands()) >= 10, "the README's command blocks were not found"


def test_every_ecoat_command_in_the_readme_exists_with_its_options():
    checked = 0
    for line in commands():
        words = shlex.split(line)
        if words[0] != "build/bin/ecoat":
            continue
        path = [w for w in words[1:3] if not w.startswith("-") and "." not in w and "/" not in w]
        r = subprocess.run([str(ECOAT), *path, "--help"], capture_output=True, text=True, check=False, timeout=30)
        assert r.returncode == 0, f"README: `{line}`: `ecoat {' '.join(path)} --help` failed: {r.stderr}"
        for option in options_of(words):
            assert option in r.stdout, f"README: `{line}`: ecoat {' '.join(path)} has no option {option}"
        checked += 1
    assert checked >= 7


def test_every_run_command_in_the_readme_is_one_run_knows():
    usage = subprocess.run([str(ROOT / "run"), "no-such-command"], capture_output=True, text=True, check=False)
    assert usage.returncode == 2
    known = re.search(r"\{(.*)\}", usage.stderr).group(1).split("|")
    text = README.read_text(encoding="utf-8")
    for name in re.findall(r"`\./run (\w+)", text):
        assert name in known, f"README names ./run {name}; run knows {known}"


def test_the_readmes_batch_commands_take_their_options():
    lines = [c for c in commands() if "-m ecoat.batch" in c]
    assert lines
    r = run_batch("--help")
    assert r.returncode == 0, r.stderr
    for line in lines:
        for option in options_of(shlex.split(line)):
            assert option in r.stdout, f"README: `{line}`: the batch has no option {option}"
