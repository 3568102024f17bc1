"""The repository keeps its promises: the README's test command is what CI runs."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).parents[1]


def _readme_commands() -> list[str]:
    blocks = re.findall(r'```\n(.*?)\n```', (ROOT / 'README.md').read_text(), flags=re.S)
    return [b.strip() for b in blocks if b.strip().startswith('python3 -m venv')]


def test_ci_runs_exactly_the_readme_test_command() -> None:
    main_job, tests = _readme_commands()[:2]
    assert 'pytest' in tests
    assert 'thermbench' in main_job
    ci_lines = [line.strip() for line in (ROOT / '.ci' / 'run').read_text().splitlines()]
    assert tests in ci_lines


def test_licence_is_gpl3_or_later() -> None:
    assert 'license = "GPL-3.0-or-later"' in (ROOT / 'pyproject.toml').read_text()
    assert 'GNU GENERAL PUBLIC LICENSE' in (ROOT / 'LICENSE').read_text()[:200]
