"""The repository keeps its promises: the README's test command is what CI runs, and the
repository is complete on its own (docs/ resolves, nothing points outside it)."""

from __future__ import annotations

import re
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pytest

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


# -- the repository stands on its own ----------------------------------------------------

#: Places outside the repository that files once pointed to (split so that this file does
#: not name them itself).
_OUTSIDE = ('DESIGN' + '.md', '..' + '/shared', '/work' + '/shared')
_LINK = re.compile(r'\[[^\]]*\]\(([^)\s]+)\)')


def _tracked_files() -> list[Path]:
    try:
        listed = subprocess.run(
            ['git', 'ls-files', '-z'], cwd=ROOT, capture_output=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip('not a git checkout')
    return [ROOT / name for name in listed.decode().split('\0') if name]


def test_no_tracked_file_points_outside_the_repository() -> None:
    found = []
    for path in _tracked_files():
        rel = path.relative_to(ROOT).as_posix()
        if rel.startswith('.ci/') or not path.is_file():
            continue
        data = path.read_bytes()
        found += [f'{rel}: {word}' for word in _OUTSIDE if word.encode() in data]
    assert not found, 'point into docs/ instead:\n' + '\n'.join(found)


def _anchors(markdown: str) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to hyphens."""
    heads = re.findall(r'^#+\s+(.+?)\s*$', markdown, flags=re.M)
    return {re.sub(r'[^\w\- ]', '', h.lower().replace('`', '')).replace(' ', '-') for h in heads}


def test_docs_exist_and_every_link_to_a_repo_path_resolves() -> None:
    pages = sorted((ROOT / 'docs').glob('*.md'))
    names = {p.name for p in pages}
    assert {'README.md', 'architecture.md', 'sequence-format.md', 'model-contract.md'} <= names
    assert 'pipelines.md' in names
    broken = []
    for page in [*pages, ROOT / 'README.md']:
        for target in _LINK.findall(page.read_text(encoding='utf-8')):
            if re.match(r'[a-z]+:', target):
                continue  # a URL
            file, _, anchor = target.partition('#')
            dest = (page.parent / file).resolve() if file else page
            where = f'{page.relative_to(ROOT)}: {target}'
            if not dest.is_relative_to(ROOT) or not dest.exists():
                broken.append(f'{where} (no such path in the repository)')
            elif anchor and anchor not in _anchors(dest.read_text(encoding='utf-8')):
                broken.append(f'{where} (no such heading)')
    assert not broken, '\n'.join(broken)


def test_pipeline_docs_list_exactly_the_schema() -> None:
    from thermbench.pipeline import SCHEMA

    documented: dict[str, set[str]] = {}
    table = None
    for line in (ROOT / 'docs' / 'pipelines.md').read_text(encoding='utf-8').splitlines():
        if heading := re.fullmatch(r'## \[([\w.]+)\]', line):
            table = heading.group(1)
            documented[table] = set()
        elif table and (row := re.match(r'\| `(\w+)` \|', line)):
            documented[table].add(row.group(1))
    assert documented == {t: set(keys) for t, keys in SCHEMA.items()}


def test_model_contract_example_builds_a_model_that_follows_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from thermbench.depth.contract import check_model
    from thermbench.depth.runner import DepthModel

    text = (ROOT / 'docs' / 'model-contract.md').read_text(encoding='utf-8')
    (code,) = re.findall(r'```python\n(.*?)```', text, flags=re.S)
    monkeypatch.chdir(tmp_path)
    exec(compile(code, 'docs/model-contract.md', 'exec'), {})
    contract = check_model(tmp_path / 'toy.onnx')
    assert contract.problems == ()
    assert [s.name for s in contract.states] == ['avg']
    assert contract.depth and contract.refined and contract.size == (160, 128)
    model = DepthModel(tmp_path / 'toy.onnx', frame_size=(160, 128), need_depth=True)
    raw = np.tile(np.arange(21000, 21160, dtype=np.uint16), (128, 1))
    first = model.step(raw, 0.0).depth
    assert first is not None
    assert abs(float(first.max()) - 1.5) < 1e-3  # 1 m + half the normalised maximum
    model.step(raw, 2.0)  # after more than the reset gap: the state starts afresh
    assert model.resets == 2


def test_extras_state_ranges_and_ci_pins_them_in_a_constraints_file() -> None:
    project = tomllib.loads((ROOT / 'pyproject.toml').read_text())['project']
    requirements = [*project['dependencies']]
    for extra in project['optional-dependencies'].values():
        requirements += extra
    assert not [r for r in requirements if '==' in r], 'a published requirement is a range'
    pins = (ROOT / 'constraints' / 'ci.txt').read_text().splitlines()
    assert 'torch==2.13.0' in pins
    tests = _readme_commands()[1]
    assert '-c constraints/ci.txt' in tests


def _first_indented_block(text: str) -> list[str]:
    rows: list[str] = []
    for line in text.splitlines():
        if line.startswith('    ') and line.strip():
            rows.append(' '.join(line.split()))
        elif rows:
            break
    return rows


def test_architecture_page_draws_the_package_docstrings_layers() -> None:
    import thermbench

    picture = _first_indented_block(thermbench.__doc__ or '')
    assert picture, 'thermbench/__init__.py draws no layer picture'
    page = (ROOT / 'docs' / 'architecture.md').read_text(encoding='utf-8')
    block = re.search(r'## Layers\n+```\n(.*?)\n```', page, flags=re.S)
    assert block, 'docs/architecture.md has no "## Layers" picture'
    assert [' '.join(row.split()) for row in block.group(1).splitlines()] == picture
