"""The package's layering, as ``thermbench/__init__.py`` states it, holds for every import.

Every ``import`` and ``from ... import`` in every module (at module level, inside
functions, under ``TYPE_CHECKING``, absolute or relative) is checked against the layer
picture in the package docstring: a module may import from its own unit (``io``,
``cli``, ``convert``, ...) and from units in rows below its own, nothing else.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / 'thermbench'


def layer_rows(docstring: str) -> list[list[str]]:
    """The layer picture's rows, top row first: the first indented block of the docstring."""
    rows: list[list[str]] = []
    for line in docstring.splitlines():
        if line.startswith('    ') and line.strip():
            rows.append(line.split())
        elif rows:
            break
    return rows


def module_name(package: Path, path: Path) -> str:
    parts = list(path.relative_to(package.parent).with_suffix('').parts)
    if parts[-1] == '__init__' and len(parts) > 1:
        parts = parts[:-1]
    return '.'.join(parts)


def unit_of(module: str) -> str:
    """``thermbench.io.tum`` -> ``io``; the package itself -> ``__init__``."""
    parts = module.split('.')
    return parts[1] if len(parts) > 1 else '__init__'


def imported(package: Path, path: Path) -> list[tuple[int, str]]:
    """(line, module) for every thermbench module that ``path`` imports, anywhere in it."""
    tree = ast.parse(path.read_text(encoding='utf-8'), filename=str(path))
    name = module_name(package, path)
    here = name if path.name == '__init__.py' else name.rpartition('.')[0]
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = node.module or ''
            if node.level:
                base = here.split('.')[: len(here.split('.')) - (node.level - 1)]
                module = '.'.join([*base, *([module] if module else [])])
            if module != package.name:
                found.append((node.lineno, module))
                continue
            # ``from thermbench import x``: x is a unit, or a name of the package itself.
            for a in node.names:
                sub = package / a.name
                unit = sub.is_dir() or sub.with_suffix('.py').is_file()
                found.append((node.lineno, f'{module}.{a.name}' if unit else module))
    prefix = f'{package.name}.'
    return [(line, m) for line, m in found if m == package.name or m.startswith(prefix)]


def layering_problems(package: Path, rows: list[list[str]]) -> list[str]:
    """Every import against the layering, as ``file:line: unit imports module (why)``."""
    height = {unit: len(rows) - i for i, row in enumerate(rows) for unit in row}
    problems = []
    for path in sorted(package.rglob('*.py')):
        here = unit_of(module_name(package, path))
        for line, target in imported(package, path):
            there = unit_of(target)
            if there == here or height[there] < height[here]:
                continue
            why = 'a higher layer' if height[there] > height[here] else 'a neighbour in its layer'
            where = path.relative_to(package.parent)
            problems.append(f'{where}:{line}: {here} imports {target} ({why})')
    return problems


ROWS = layer_rows(ast.get_docstring(ast.parse((PACKAGE / '__init__.py').read_text())) or '')


def test_the_layer_picture_places_every_unit_of_the_package_once() -> None:
    units = [unit for row in ROWS for unit in row]
    assert len(units) == len(set(units)), f'a unit is in two rows: {ROWS}'
    on_disk = {
        p.stem if p.is_file() else p.name
        for p in PACKAGE.iterdir()
        if p.suffix == '.py' or (p / '__init__.py').is_file()
    }
    assert set(units) == on_disk, (
        f'thermbench/__init__.py does not place {sorted(on_disk - set(units))} '
        f'or places {sorted(set(units) - on_disk)}, which do not exist'
    )


def test_no_module_imports_from_a_higher_layer_or_a_neighbour() -> None:
    problems = layering_problems(PACKAGE, ROWS)
    assert not problems, 'imports against the layering:\n' + '\n'.join(problems)


@pytest.mark.parametrize(
    ('source', 'expected'),
    [
        ('from thermbench.cli.simulate import x\n', 'io imports thermbench.cli.simulate'),
        ('def f():\n    from ..pipeline import run\n', 'io imports thermbench.pipeline'),
        ('import thermbench.depth.register\n', 'io imports thermbench.depth.register'),
        ('from thermbench import convert\n', 'io imports thermbench.convert'),
        ('if TYPE_CHECKING:\n    from thermbench.slam import run\n', 'io imports thermbench.slam'),
        ('from thermbench.io.paths import check\n', None),
        ('from . import paths\n', None),
        ('from thermbench import __version__\n', None),
        ('from thermbench.errors import InputError\n', None),
    ],
)
def test_the_check_sees_an_upward_import_in_every_form(
    tmp_path: Path, source: str, expected: str | None
) -> None:
    package = tmp_path / 'thermbench'
    (package / 'io').mkdir(parents=True)
    (package / 'slam').mkdir()
    for name in ('cli', 'pipeline', 'depth', 'convert', 'errors', '__init__'):
        (package / f'{name}.py').write_text('')
    (package / 'io' / '__init__.py').write_text('')
    (package / 'io' / 'mod.py').write_text(source)
    problems = layering_problems(package, ROWS)
    if expected is None:
        assert problems == []
    else:
        (problem,) = problems
        assert problem.startswith('thermbench/io/mod.py:')
        assert problem.endswith(f'{expected} (a higher layer)')


def test_a_neighbour_in_the_same_layer_is_refused(tmp_path: Path) -> None:
    package = tmp_path / 'thermbench'
    (package / 'slam').mkdir(parents=True)
    (package / 'sim.py').write_text('')
    (package / 'slam' / 'run.py').write_text('from thermbench.sim import simulate\n')
    (problem,) = layering_problems(package, ROWS)
    assert problem == (
        'thermbench/slam/run.py:1: slam imports thermbench.sim (a neighbour in its layer)'
    )
