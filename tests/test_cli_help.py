"""Every command's and subcommand's ``--help`` prints (argparse formats help with %)."""

from __future__ import annotations

import argparse

import pytest

from thermbench.cli.main import build_parser


def _parsers(parser: argparse.ArgumentParser, prefix: list[str]) -> list[list[str]]:
    found = [prefix]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                found += _parsers(sub, [*prefix, name])
    return found


COMMANDS = _parsers(build_parser(), [])


def test_there_are_commands_and_subcommands() -> None:
    assert ['convert', 'bag'] in COMMANDS and ['model', 'bench'] in COMMANDS
    assert len(COMMANDS) > 15


@pytest.mark.parametrize('argv', COMMANDS, ids=lambda a: ' '.join(a) or 'thermbench')
def test_help_prints(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        build_parser().parse_args([*argv, '--help'])
    assert done.value.code == 0
    assert 'usage: thermbench' in capsys.readouterr().out
