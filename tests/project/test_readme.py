"""The README: its length, its Python example and every CLI line it shows, run as written.

The ``make`` and ``pip`` lines are exempt (they build a virtual environment or install). Every
``dipcontrol`` line is checked twice: each flag it names is a flag of that command (its
``--help`` text lists it), and the line runs with exit code 0, either as written with small
arguments added (the cheap commands) or with ``--help`` appended.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from _helpers import ROOT

README = ROOT / "README.md"
MAX_LINES = 180

# Extra arguments that keep a real run small; later flags override the README's (argparse).
SMALL_RUNS = {
    "linearize": [],
    "run": ["--t-final", "1", "--no-animation", "--no-plots", "--no-report"],
    "compare": ["--t-final", "2"],
}


def _blocks(language: str) -> list[str]:
    """The bodies of the README's fenced blocks of ``language`` (a regular expression)."""
    text = README.read_text(encoding="utf-8")
    return re.findall(rf"^```(?:{language})\n(.*?)^```", text, flags=re.S | re.M)


def _cli_lines() -> list[list[str]]:
    lines = []
    for block in _blocks("sh|bash|shell|console"):
        for line in block.splitlines():
            words = shlex.split(line, comments=True)
            if words and words[0] == "dipcontrol":
                lines.append(words)
    return lines


def _dipcontrol(args: list[str], cwd: Path, capsys, monkeypatch) -> tuple[int, str, str]:
    """``dipcontrol ARGS`` in ``cwd``, in this process (the CLI's own ``main``, as the console
    script calls it): (exit code, stdout, stderr). ``test_cli.py`` starts the console script in
    a process of its own."""
    from dipcontrol import cli

    monkeypatch.chdir(cwd)
    try:
        code = cli.main(args)
    except SystemExit as exc:  # argparse's --help
        code = exc.code or 0
    out, err = capsys.readouterr()
    return code, out, err


def test_readme_is_at_most_180_lines():
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n <= MAX_LINES, f"README.md has {n} lines, at most {MAX_LINES}"


def test_readme_shows_one_python_example_and_every_command():
    assert len(_blocks("python")) == 1
    shown = {words[1] for words in _cli_lines()}
    assert shown == {
        "linearize",
        "run",
        "compare",
        "tune",
        "analyze",
        "swingup",
        "benchmark",
        "leaderboard",
        "report",
    }


def test_python_example_runs(tmp_path):
    (example,) = _blocks("python")
    script = tmp_path / "example.py"
    script.write_text(example, encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "MPLBACKEND": "Agg"}
    done = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    # the example's comments state what it prints
    assert done.stdout.splitlines()[0].startswith("True")
    assert done.stdout.splitlines()[1] == "stabilized"


@pytest.mark.parametrize("words", _cli_lines(), ids=lambda w: " ".join(w[1:3]))
def test_cli_line_names_only_real_flags(words, tmp_path, capsys, monkeypatch):
    command = words[1]
    code, helped, err = _dipcontrol([command, "--help"], tmp_path, capsys, monkeypatch)
    assert code == 0, err
    for flag in (w.split("=")[0] for w in words[2:] if w.startswith("--")):
        assert re.search(rf"(?<![\w-]){re.escape(flag)}(?![\w-])", helped), (
            f"{flag} is not a flag of dipcontrol {command}"
        )


@pytest.mark.parametrize("words", _cli_lines(), ids=lambda w: " ".join(w[1:3]))
def test_cli_line_runs(words, tmp_path, capsys, monkeypatch):
    command = words[1]
    if command in SMALL_RUNS:
        args = [*words[1:], *SMALL_RUNS[command]]
        if command in ("run", "compare") and "--out" not in args:
            args += ["--out", str(tmp_path / command)]
    elif command == "report":
        # a real folder to rebuild: the smallest run, in place of the README's runs/default
        run = [*SMALL_RUNS["run"], "--out", str(tmp_path / "runs" / "default")]
        assert _dipcontrol(["run", *run], tmp_path, capsys, monkeypatch)[0] == 0
        args = words[1:]
    else:
        args = [*words[1:], "--help"]
    code, _, err = _dipcontrol(args, tmp_path, capsys, monkeypatch)
    assert code == 0, f"dipcontrol {' '.join(args)}\n{err}"
    if command == "report":
        assert (tmp_path / "runs" / "default" / "report.html").is_file()
