"""Every command's --help as a user reads it: plain text on stdout, exit 0; no arguments: usage on stderr, exit 2.

The commands other than ``run`` are called in-process through the dispatcher (``main(argv)``,
the same path ``python -m softgrasp`` takes): their imports are shared with the rest of the
suite, so this stays cheap. ``run --help`` and the bare command go through a real process once.
"""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from softgrasp.__main__ import _COMMANDS, main

_IN_PROCESS = [c for c in _COMMANDS if c != "run"]
# what a terminal should never show: RST roles and literals, Hydra's own banner
_MARKUP = re.compile(r"``|:(mod|func|class|data|meth|attr):`|powered by Hydra")


def _plain(text: str) -> None:
    assert text.strip(), "empty help"
    bad = _MARKUP.search(text)
    assert bad is None, f"markup {bad.group(0)!r} in:\n{text}"


@pytest.mark.parametrize("cmd", _IN_PROCESS)
@pytest.mark.parametrize("flag", ["--help", "-h"])
def test_each_command_prints_plain_help_on_stdout(cmd, flag, capsys):
    assert main([cmd, flag]) == 0
    out = capsys.readouterr()
    _plain(out.out)
    assert out.err == "" and "error:" not in out.out.splitlines()[0]
    assert "usage" in out.out.lower()


def test_help_command_is_the_commands_help(capsys):
    assert main(["help", "calibrate"]) == 0
    via_help = capsys.readouterr().out
    assert main(["calibrate", "--help"]) == 0
    assert capsys.readouterr().out == via_help


def test_help_on_a_command_that_does_not_exist_says_so(capsys):
    assert main(["help", "frob"]) == 2  # (it printed the usage and exited 0, as if frob were a command)
    out = capsys.readouterr()
    assert out.out == "" and out.err.strip() == ("softgrasp: error: help: unknown command 'frob'; commands: "
                                                 + ", ".join(_COMMANDS))


@pytest.mark.parametrize("argv", [["--help"], ["-h"], ["help"]])
def test_top_level_help_lists_every_command_on_stdout(argv, capsys):
    assert main(argv) == 0
    out = capsys.readouterr()
    _plain(out.out)
    assert out.err == ""
    for cmd in _COMMANDS:
        assert re.search(rf"^  {cmd}\s", out.out, re.M), cmd
    assert "view  " in out.out and "127.0.0.1" in out.out


def test_no_arguments_prints_the_usage_on_stderr_and_exits_2():
    p = subprocess.run([sys.executable, "-m", "softgrasp"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and p.stdout == ""
    _plain(p.stderr)
    assert "Commands:" in p.stderr


def test_unknown_command_is_one_line_exit_2(capsys):
    assert main(["frobnicate"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("softgrasp: error: unknown command 'frobnicate'")


def test_run_help_opens_with_softgrasps_own_text():
    """Through a real process, as a user types it: softgrasp's text first, the groups, the config."""
    p = subprocess.run([sys.executable, "-m", "softgrasp", "run", "--help", "object=tri_prism"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    _plain(p.stdout)
    assert p.stdout.startswith("python -m softgrasp run [overrides]")
    assert "Config groups (group=option):" in p.stdout and "  object:" in p.stdout
    assert "name: tri_prism" in p.stdout  # the composed config, with the overrides
    assert "hydra:" not in p.stdout and "Hydra" not in p.stdout and p.stderr == ""


def test_run_help_with_a_bad_override_is_one_line(capsys):
    with pytest.raises(SystemExit) as e:
        main(["run", "-h", "object=nosuch"])
    assert e.value.code == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "Could not find 'object/nosuch'" in err[0]


def test_output_cut_by_a_pipe_ends_quietly(monkeypatch):
    """`softgrasp report --help | head -1` (the script calls main directly): a BrokenPipeError ends the
    command with 141, as a shell's own commands do, not a traceback."""
    import softgrasp.__main__ as cli

    def cut(argv):
        raise BrokenPipeError(32, "Broken pipe")

    sent = []
    monkeypatch.setattr(cli, "_main", cut)
    monkeypatch.setattr(cli.os, "dup2", lambda a, b: sent.append(b))  # (not onto pytest's own capture of fd 1)
    assert cli.main(["report", "--help"]) == 141
    assert len(sent) == 1  # stdout sent to /dev/null, so the interpreter's last flush does not raise again
