"""An output may never be, contain or lie inside an input (the user's recording)."""

from __future__ import annotations

from pathlib import Path

import pytest
from disks import FILLER, fill, tmpfs

from thermbench.errors import InputError
from thermbench.io.paths import check_output_apart, refuse_existing, write_atomic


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


def test_write_atomic_writes_text_or_bytes_and_leaves_no_temporary_file(tmp_path: Path) -> None:
    text, data = tmp_path / 'r.json', tmp_path / 'f.png'
    text.write_text('old')
    write_atomic(text, '{"é": 1}\n')
    write_atomic(data, b'\x89PNG\x00')
    assert text.read_text(encoding='utf-8') == '{"é": 1}\n'
    assert data.read_bytes() == b'\x89PNG\x00'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['f.png', 'r.json']


def test_write_atomic_keeps_the_old_file_when_the_check_refuses_the_new_one(
    tmp_path: Path,
) -> None:
    out = tmp_path / 'voc.txt'
    out.write_text('keep me')
    seen: list[str] = []

    def refuse(tmp: Path) -> None:
        seen.append(tmp.read_text())  # the check reads the complete new file
        msg = 'malformed'
        raise InputError(msg)

    with pytest.raises(InputError, match='malformed'):
        write_atomic(out, 'new', check=refuse)
    assert seen == ['new']
    assert out.read_text() == 'keep me'
    assert list(tmp_path.iterdir()) == [out]


def test_write_atomic_on_a_full_disk_raises_and_keeps_the_old_file(tmp_path: Path) -> None:
    with tmpfs(tmp_path / 'disk', size='1m') as disk:
        out = disk / 'report.json'
        out.write_text('old')
        fill(disk)
        with pytest.raises(OSError, match='No space left'):
            write_atomic(out, 'x' * 100_000)
        assert out.read_text() == 'old'
        assert sorted(p.name for p in disk.iterdir()) == [FILLER, 'report.json']


def test_refuse_existing_is_one_line_naming_the_first_output_and_force(tmp_path: Path) -> None:
    a, b, c = tmp_path / 'a.json', tmp_path / 'b.png', tmp_path / 'c.png'
    refuse_existing([a, b], force=False)  # nothing there
    b.write_text('x')
    (tmp_path / 'gone').symlink_to(tmp_path / 'nowhere')
    c.write_text('x')
    with pytest.raises(InputError) as err:
        refuse_existing([a, b, c], force=False)
    assert str(err.value) == f'{b} exists (and 1 more of its outputs); pass --force to replace it'
    with pytest.raises(InputError, match='gone exists; pass --force'):
        refuse_existing([tmp_path / 'gone'], force=False)  # a dangling link is there too
    refuse_existing([a, b, c], force=True)
