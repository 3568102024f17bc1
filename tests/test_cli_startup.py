"""``thermbench --version`` and ``--help`` start without the heavy libraries.

evo, matplotlib, scipy.spatial, torch and onnxruntime cost seconds to import, numpy and
OpenCV a tenth of one; a command imports them in its ``run``, never to register its
flags. Checked in a fresh interpreter (``sys.modules`` after each help), since this test
process has imported them already.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import tomllib
from importlib import metadata
from pathlib import Path

import pytest

from thermbench.cli.main import build_parser

HEAVY = ('evo', 'matplotlib', 'scipy', 'torch', 'onnxruntime', 'numpy', 'cv2')


def _command_paths() -> list[list[str]]:
    """Every command and subcommand, as the argv that names it."""
    import argparse

    def walk(parser: argparse.ArgumentParser, path: list[str]) -> list[list[str]]:
        found = [path]
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    found += walk(sub, [*path, name])
        return found

    return walk(build_parser(), [])


def _run(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, '-c', textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_version_and_every_help_import_none_of_the_heavy_libraries() -> None:
    paths = [['--version'], *([*p, '--help'] for p in _command_paths())]
    assert len(paths) > 15
    done = _run(f"""
        import contextlib, io, json, sys
        from thermbench.cli.main import main
        heavy = {HEAVY!r}
        loaded = {{}}
        for argv in {paths!r}:
            with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
                main(argv)
            loaded[' '.join(argv)] = sorted(
                m for m in sys.modules if any(m == h or m.startswith(h + '.') for h in heavy)
            )
        print(json.dumps(loaded))
    """)
    assert done.returncode == 0, done.stderr
    loaded = json.loads(done.stdout)
    assert set(loaded) == {' '.join(p) for p in paths}
    first = next(((argv, mods) for argv, mods in loaded.items() if mods), None)
    assert first is None, f'thermbench {first[0]} imported {first[1][:5]}'


@pytest.mark.parametrize('argv', [['--version'], ['convert', 'bag', '--help']])
def test_the_entry_point_prints_version_and_convert_help_without_numpy_or_opencv(
    argv: list[str],
) -> None:
    # ``python -m thermbench`` itself, one fresh interpreter per command line.
    done = _run(f"""
        import runpy, sys
        sys.argv = ['thermbench', *{argv!r}]
        try:
            runpy.run_module('thermbench', run_name='__main__', alter_sys=True)
        except SystemExit as end:
            code = end.code
        print('exit', code, sorted(m for m in ('numpy', 'cv2') if m in sys.modules))
    """)
    assert done.returncode == 0, done.stderr
    *printed, last = done.stdout.splitlines()
    assert last == 'exit 0 []'
    assert printed[0].startswith('thermbench 0.' if argv == ['--version'] else 'usage: ')


def test_the_version_is_the_installed_distributions() -> None:
    import thermbench

    assert thermbench.__version__ == metadata.version('thermbench')
    pyproject = tomllib.loads((Path(__file__).parents[1] / 'pyproject.toml').read_text())
    assert 'version' in pyproject['project']['dynamic']
    assert pyproject['tool']['setuptools']['dynamic']['version'] == {
        'attr': 'thermbench.__version__'
    }


def test_ctrl_c_while_the_command_modules_load_is_interrupted_exit_130() -> None:
    # A KeyboardInterrupt raised by the import system, as Ctrl-C during a slow import is.
    done = _run("""
        import sys

        class CtrlC:
            def find_spec(self, name, path=None, target=None):
                if name == 'thermbench.cli.ate':
                    raise KeyboardInterrupt
                return None

        sys.meta_path.insert(0, CtrlC())
        from thermbench.cli.main import main

        sys.exit(main(['ate', '--help']))
    """)
    assert done.returncode == 130
    assert done.stderr == 'thermbench: interrupted\n'


def test_the_names_help_shows_are_the_ones_the_library_uses() -> None:
    from thermbench.evaluation import choices, formats, trajectory
    from thermbench.io import bagformat, bagwrite
    from thermbench.sim import SCENARIOS
    from thermbench.sim.names import SCENARIO_NAMES
    from thermbench.thermal import colormap, names, refine

    assert tuple(SCENARIOS) == SCENARIO_NAMES
    assert trajectory.ALIGNMENTS is choices.ALIGNMENTS
    assert trajectory.MAX_DT_S == choices.MAX_DT_S
    assert formats.TrajectoryFormat is choices.TrajectoryFormat
    assert bagwrite.COMPRESSIONS is bagformat.COMPRESSIONS
    # The same methods in the same order with the same lines, and every colour map the
    # help offers is one this OpenCV build has.
    assert list(refine.REFINE_METHODS.items()) == list(names.REFINE_METHODS.items())
    assert colormap.COLORMAPS == names.COLORMAP_NAMES


def test_importing_the_pipeline_and_plots_leaves_the_users_backend_and_pyplot_alone() -> None:
    done = _run("""
        import sys
        import matplotlib

        matplotlib.use('svg')  # a notebook's or a user's own choice
        import thermbench.evaluation.plots
        import thermbench.pipeline

        print(matplotlib.get_backend(), 'matplotlib.pyplot' in sys.modules)
    """)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ['svg', 'False']
