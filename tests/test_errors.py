"""Error types per concern, and stage/member errors chained (not rewritten in place)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from thermbench.cli import main as cli
from thermbench.errors import (
    BagError,
    InputError,
    SequenceError,
    ThermbenchError,
    TrajectoryError,
    prefixed,
)
from thermbench.evaluation.formats import read_trajectory as read_any_trajectory
from thermbench.io.tum import read_associations, read_image_list, read_trajectory
from thermbench.pipeline import run_pipeline, run_suite

if TYPE_CHECKING:
    from pathlib import Path


def _pipelines(tmp_path: Path) -> tuple[Path, Path]:
    """A pipeline whose bag is not a bag (its convert stage fails), and a suite of it."""
    (tmp_path / 'bad.bag').write_bytes(b'not a bag at all\n' * 64)
    pipe = tmp_path / 'p.toml'
    pipe.write_text('[pipeline]\nname = "p"\n[input]\nbag = "bad.bag"\n[slam]\nruns = 1\n')
    suite = tmp_path / 's.toml'
    suite.write_text('[pipeline]\nname = "s"\n[suite]\npipelines = ["p.toml"]\n')
    return pipe, suite


def test_a_failed_stage_raises_its_own_type_chained_to_the_original(tmp_path: Path) -> None:
    pipe, _ = _pipelines(tmp_path)
    with pytest.raises(BagError) as caught:
        run_pipeline(pipe, out_root=tmp_path / 'out')
    err = caught.value
    assert str(err).startswith('stage convert failed: ') and 'bad.bag' in str(err)
    cause = err.__cause__
    assert type(cause) is BagError and cause is not err
    assert str(err) == f'stage convert failed: {cause}'  # the original is left as it was


def test_a_failed_suite_member_is_named_in_a_chained_error(tmp_path: Path) -> None:
    _, suite = _pipelines(tmp_path)
    with pytest.raises(BagError) as caught:
        run_suite(suite, out_root=tmp_path / 'out')
    err = caught.value
    assert str(err).startswith('p.toml: stage convert failed: ')
    stage = err.__cause__
    assert isinstance(stage, BagError) and str(stage).startswith('stage convert failed: ')
    assert isinstance(stage.__cause__, BagError)
    assert not str(stage.__cause__).startswith('stage ')


def test_the_cli_still_prints_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, suite = _pipelines(tmp_path)
    assert cli.main(['run', str(suite), '--out', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith('thermbench run: error: p.toml: stage convert failed: ')


def test_prefixed_keeps_the_class_and_attributes_and_leaves_the_original() -> None:
    class CodedError(InputError):
        pass

    original = CodedError('boom')
    original.code = 7  # type: ignore[attr-defined]
    new = prefixed(original, 'stage x failed: ')
    assert type(new) is CodedError and str(new) == 'stage x failed: boom'
    assert new.code == 7  # type: ignore[attr-defined]
    assert original.args == ('boom',)


def test_sequence_and_trajectory_readers_raise_their_own_input_errors(tmp_path: Path) -> None:
    bad = tmp_path / 'bad.txt'
    bad.write_text('1.0 2.0 3.0\n')
    for reader, kind in (
        (read_trajectory, TrajectoryError),
        (read_any_trajectory, TrajectoryError),
        (read_associations, SequenceError),
        (read_image_list, SequenceError),
    ):
        with pytest.raises(kind) as caught:
            reader(bad)
        assert isinstance(caught.value, InputError) and caught.value.exit_code == 2
    assert not issubclass(TrajectoryError, SequenceError)
    assert issubclass(SequenceError, ThermbenchError)
