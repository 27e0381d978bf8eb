"""Every fenced ``dcl-sym`` or ``make`` line of docs/guide/ is checked: each command
parses (its sub-command and every option exist, a synopsis names only real options),
each ``make`` target exists, and the cheap commands run here at a reduced size (a short
horizon, few samples, a small grid; the output in a temporary folder). The commands only
parsed are listed below with the reason, so a command added to the docs must be placed
in one list or the other."""

from __future__ import annotations

import re
import shlex

import pytest

from dcl_sym.cli import build_parser, main
from tests.conftest import ROOT

GUIDE = ROOT / "docs" / "guide"

#: A run of 0.2 s without the paper's disturbance steps (they start after it).
SHORT = ["--set", "simulation.T=0.2", "--set", "disturbance.left.steps=[]",
         "--set", "disturbance.right.steps=[]"]

#: Commands that are only parsed, by their first words: why they are not run here.
PARSED_ONLY = {
    "dcl-sym compare --controllers all": "every controller on every scenario: minutes "
                                         "(tests/studies/test_compare.py runs it in small)",
    "dcl-sym compare --controllers paper,deluca_ct": "FILE.toml stands for the user's own "
                                                     "scenario",
    "dcl-sym compare --scenarios mujoco_slip": "a MuJoCo comparison of every controller",
    "dcl-sym compare --tuned-by": "every controller tuned on MuJoCo: tens of minutes "
                                  "(tests/studies/test_compare_tuned.py at a tiny budget)",
    "dcl-sym crosscheck": "open and closed loop against MuJoCo: tens of seconds "
                          "(tests/sim/test_mujoco_plant.py)",
    "dcl-sym tune": "a tuning on MuJoCo: minutes (tests/studies/test_tune.py tunes at a "
                    "reduced budget)",
    "dcl-sym simulate --config build/tuned.toml": "the file `dcl-sym tune` writes",
    "dcl-sym excite --config examples/identify_robot.toml": "a 20 s MuJoCo log at 1 kHz "
                                                            "(tests/studies/test_identify.py "
                                                            "runs excite --mujoco small)",
    "dcl-sym identify --log run.csv --config examples": "the log the line before writes "
                                                        "(identified in about a minute)",
    "dcl-sym verify --config build/tuned.toml": "the same file (tests/verify/test_tuned.py "
                                                "runs it on a small one)",
    "dcl-sym margins --config build/tuned.toml": "the same file (tests/cli/test_design.py)",
    "dcl-sym firmware --config build/tuned.toml": "the same file; a cross-build and qemu "
                                                  "(tests/cli/test_design.py)",
    "make verify": "the verifier's whole run (tests/verify)",
    "make test": "the suite itself",
}

#: Options whose value is cut down for the run here: option -> value.
REDUCED = {"--samples": "4", "--grid": "2"}


def _commands() -> list[tuple[str, str]]:
    """(page:line, command) of every fenced dcl-sym or make line, continuation lines
    joined and the trailing comment removed."""
    found = []
    for page in sorted(GUIDE.glob("*.md")):
        lines, inside, k = page.read_text().splitlines(), False, 0
        while k < len(lines):
            line = lines[k]
            if line.lstrip().startswith("```"):
                inside = not inside
            elif inside and re.match(r"\s*(dcl-sym|make)\b", line):
                where, text = f"{page.name}:{k + 1}", line
                while text.rstrip().endswith("\\"):
                    k += 1
                    text = text.rstrip()[:-1] + " " + lines[k].strip()
                found.append((where, text.split(" #")[0].strip()))
            k += 1
    return found


COMMANDS = _commands()


def _only_parsed(command: str) -> bool:
    return any(command.startswith(start) for start in PARSED_ONLY)


def _synopsis(command: str) -> bool:
    """A usage line: optional parts in brackets, placeholders in capitals."""
    return "[" in command and "=" not in command.split("[")[0]


def test_the_guide_has_commands_and_each_only_parsed_one_is_there():
    assert len(COMMANDS) >= 10
    for start in PARSED_ONLY:
        assert any(command.startswith(start) for _, command in COMMANDS), start


@pytest.mark.parametrize("where, command", COMMANDS, ids=[w for w, _ in COMMANDS])
def test_every_command_of_the_guide_parses(where, command):
    words = shlex.split(command)
    if words[0] == "make":
        targets = re.findall(r"^([\w.-]+):", (ROOT / "Makefile").read_text(), re.M)
        assert words[1] in targets, f"{where}: no make target {words[1]}"
        return
    parser = build_parser()
    if _synopsis(command):  # every option it names is one of the command's
        sub = parser._subparsers._group_actions[0].choices[words[1]]
        known = {o for action in sub._actions for o in action.option_strings}
        named = set(re.findall(r"--[\w-]+", command))
        assert named <= known, f"{where}: {sorted(named - known)} are not options"
        return
    parser.parse_args(words[1:])  # SystemExit (exit 2) on a bad option or value


def _reduced(words: list[str], tmp_path) -> list[str]:
    """The command at a reduced size, its outputs in ``tmp_path``."""
    out = []
    for k, word in enumerate(words):
        before = words[k - 1] if k else ""
        if before in ("--out", "--plots"):
            word = str(tmp_path / word.replace("/", "_"))
        elif before in REDUCED:
            word = REDUCED[before]
        elif before == "--set" and word.startswith("simulation.T="):
            word = "simulation.T=0.2"
        out.append(word)
    return out + SHORT


RUN = [(w, c) for w, c in COMMANDS if c.startswith("dcl-sym") and not _synopsis(c)
       and not _only_parsed(c)]


@pytest.mark.parametrize("where, command", RUN, ids=[w for w, _ in RUN])
def test_the_cheap_commands_of_the_guide_run(where, command, tmp_path, capsys, simulator):
    argv = _reduced(shlex.split(command)[1:], tmp_path)
    code = main([*argv, "--cache", str(simulator.cache_dir)])
    out, err = capsys.readouterr()
    assert code == 0, f"{where}: {shlex.join(argv)}\n{out}{err}"
    assert "wrote " in out or "runs (" in out, out
