"""An output may never be, contain or lie inside an input (the user's recording)."""

from __future__ import annotations

from pathlib import Path

import pytest

from thermbench.errors import InputError
from thermbench.io.paths import check_output_apart


def test_output_equal_to_input_is_refused(tmp_path: Path) -> None:
    bag = tmp_path / 'x.mcap'
    bag.write_bytes(b'bag')
    with pytest.raises(InputError, match=r'is the input'):
        check_output_apart(bag, [bag], what='OUT')


def test_output_holding_the_input_is_refused(tmp_path: Path) -> None:
    bag = tmp_path / 'data' / 'x.bag'
    bag.parent.mkdir()
    bag.write_bytes(b'bag')
    with pytest.raises(InputError, match=r'contains the input'):
        check_output_apart(tmp_path / 'data', [bag])


def test_output_inside_an_input_directory_is_refused(tmp_path: Path) -> None:
    seq = tmp_path / 'seq'
    seq.mkdir()
    with pytest.raises(InputError, match=r'lies inside the input'):
        check_output_apart(seq / 'runs', [seq])


def test_a_ros2_storage_file_stands_for_its_bag_directory(tmp_path: Path) -> None:
    bag = tmp_path / 'rec'
    bag.mkdir()
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
    (bag / 'rec_0.db3').write_bytes(b'')
    with pytest.raises(InputError, match=r'is the input'):
        check_output_apart(bag, [bag / 'rec_0.db3'])


def test_a_link_to_the_input_is_seen_through(tmp_path: Path) -> None:
    bag = tmp_path / 'x.mcap'
    bag.write_bytes(b'bag')
    link = tmp_path / 'out'
    link.symlink_to(bag)
    with pytest.raises(InputError):
        check_output_apart(link, [bag])


def test_siblings_are_fine(tmp_path: Path) -> None:
    bag = tmp_path / 'x.mcap'
    bag.write_bytes(b'bag')
    check_output_apart(tmp_path / 'x_seq', [bag])
    check_output_apart(tmp_path / 'x.mcap.seq', [bag])
