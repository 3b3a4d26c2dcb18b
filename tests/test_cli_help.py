"""The command line's help wraps to the terminal (issue 31): help texts are flowing
paragraphs that the formatter wraps, with no line breaks of the source's in them."""

import re

import pytest
from typer.testing import CliRunner

from mefx.cli import app

COMMANDS = [info.name or info.callback.__name__ for info in app.registered_commands]


def _help(args, columns):
    r = CliRunner().invoke(app, [*args, "--help"], env={"COLUMNS": str(columns)})
    assert r.exit_code == 0, r.output
    return r.output.splitlines()


@pytest.mark.parametrize("args", [[], *([c] for c in COMMANDS)], ids=["mefx", *COMMANDS])
def test_help_has_no_hard_breaks_and_fits_a_narrow_terminal(args):
    wide = _help(args, 2000)            # every help text fits one line: a second is a break
    continued = [line.strip(" │") for line in wide if re.match(r"│ {4,}\S", line)]
    assert continued == []
    description = [k for k, line in enumerate(wide) if line.startswith(" Usage:")][0] + 2
    assert wide[description + 1].strip() == ""   # the command's own text: one paragraph line
    narrow = _help(args, 40)
    assert max(map(len, narrow)) <= 40
