"""Open any ROS bag, list its topics and stream its messages in time order.

One entry point, :func:`open_bag`, reads ROS1 ``.bag`` files, ROS2 bag directories
(sqlite3 or MCAP storage) and bare ``.db3`` and ``.mcap`` files through rosbags'
``AnyReader``. ROS2 bags are deserialised with the definitions they carry, falling back
to ROS2 Humble; ROS1 bags always carry theirs.

This is the boundary where a damaged file becomes one :class:`~thermbench.errors.BagError`
that names the file, says what is wrong and what to do. rosbags reports damage through
many exception types, not all of them its own *(measured with rosbags 0.11: truncated,
empty, foreign and garbled files of every format)*; they are caught here, at opening and
while streaming, and never escape. A truncated MCAP can still be read up to the break
with ``salvage=True`` (mcap's non-seeking reader).

It deliberately does not decode messages into arrays (``thermbench.io.messages``), choose
topics (``thermbench.io.topics``) or write bags (``thermbench.io.bagwrite``).
"""

from __future__ import annotations

import struct
import sys
from contextlib import suppress
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import apsw
import mcap.exceptions
import zstandard
from mcap.reader import NonSeekingReader
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag1 import ReaderError as Ros1ReaderError
from rosbags.rosbag2 import ReaderError as Ros2ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

from thermbench.errors import BagError, InputError
from thermbench.io.messages import COMPRESSED_IMAGE, IMAGE, TF_MESSAGE, StaticTransforms

if sys.version_info >= (3, 14):  # pragma: no cover
    from compression.zstd import ZstdError
else:
    from backports.zstd import ZstdError

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator
    from types import TracebackType
    from typing import BinaryIO, Self

    from rosbags.interfaces import Connection
    from rosbags.typesys.store import Typestore

    from thermbench.io.bagformat import BagFormat

#: What rosbags (and the libraries under it) raise on damaged input *(measured)*:
#: its own errors on most truncations; ``apsw`` errors mid-iteration on a damaged db3;
#: ``RuntimeError`` from lz4 and ``ZstdError`` on garbled compressed chunks;
#: ``OverflowError``/``MemoryError``/``ValueError`` on garbled MCAP record lengths;
#: ``UnicodeDecodeError`` on garbled record headers; ``AssertionError`` from the ROS1
#: reader's consistency checks; ``KeyError`` on a garbled type name; ``TypeError`` on an
#: MCAP cut inside its magic. Caught only around calls into rosbags, never our own code.
READ_ERRORS: tuple[type[BaseException], ...] = (
    AnyReaderError,
    Ros1ReaderError,
    Ros2ReaderError,
    SerdeError,
    TypesysError,
    apsw.Error,
    ZstdError,
    zstandard.ZstdError,
    mcap.exceptions.McapError,
    struct.error,
    EOFError,
    OSError,
    ValueError,  # UnicodeDecodeError included
    KeyError,
    IndexError,
    TypeError,
    OverflowError,
    MemoryError,
    AssertionError,
    RuntimeError,  # lz4 decompression
)

_MAGIC: dict[str, bytes] = {
    'ros1': b'#ROSBAG V2.0\n',
    'ros2': b'SQLite format 3\x00',
    'mcap': b'\x89MCAP0\r\n',
}
_SUFFIX_FORMAT: dict[str, BagFormat] = {'.bag': 'ros1', '.db3': 'ros2', '.mcap': 'mcap'}
_NOUN = {'ros1': 'ROS1 bag', 'ros2': 'sqlite3 (.db3) bag', 'mcap': 'MCAP'}
_SUFFIX = {'ros1': '.bag', 'ros2': '.db3', 'mcap': '.mcap'}
_REMEDY = {
    'ros1': 're-record it, or rebuild its index with `rosbag reindex` (ROS1) and try again',
    'ros2': 're-record it, or rescue what sqlite can still read with `sqlite3 {file} .recover`',
    'mcap': 're-record it, or salvage what precedes the break with --salvage',
}
_FOREIGN = (
    'thermbench reads ROS1 .bag files, ROS2 bag directories, and .db3 or .mcap files: '
    'check the path'
)


@dataclass(frozen=True)
class TopicInfo:
    """What a bag holds on one topic.

    Attributes:
        name: The topic, e.g. ``/thermal/image_raw``.
        msgtype: The ROS2-style type name, e.g. ``sensor_msgs/msg/Image``.
        count: Messages on the topic.
        first_ns: Receive time of its first message (bag time, ns).
        last_ns: Receive time of its last message (bag time, ns).
        rate_hz: Mean rate from count and span; None for fewer than two messages.
        encoding: Image topics: ``Image.encoding`` or ``CompressedImage.format`` of the
            first message; None otherwise.
        width: Image topics: width of the first raw ``Image``; None otherwise.
        height: Image topics: height of the first raw ``Image``; None otherwise.
        frame_id: Image topics: ``header.frame_id`` of the first message; None otherwise.

    """

    name: str
    msgtype: str
    count: int
    first_ns: int | None
    last_ns: int | None
    rate_hz: float | None
    encoding: str | None = None
    width: int | None = None
    height: int | None = None
    frame_id: str | None = None

    @property
    def is_image(self) -> bool:
        """Whether the topic carries ``Image`` or ``CompressedImage`` messages."""
        return self.msgtype in {IMAGE, COMPRESSED_IMAGE}


def open_bag(path: Path, *, salvage: bool = False) -> Bag:
    """Open a bag of any supported format; use the result as a context manager.

    Args:
        path: A ROS1 ``.bag`` file, a ROS2 bag directory, or a ``.db3`` or ``.mcap`` file.
        salvage: For MCAP, read with mcap's non-seeking reader, which needs neither index
            nor footer and stops quietly at the first damaged record, so a truncated
            recording yields what precedes the break (:attr:`Bag.salvage_note` says where
            it stopped). Other formats are opened normally.

    Raises:
        BagError: Missing, empty, foreign, truncated or corrupt.

    """
    path = Path(path)
    fmt, storage = _identify(path)
    if salvage and fmt == 'mcap':
        return Bag(path, fmt, storage=storage, salvage=True)
    return Bag(path, fmt, storage=storage)


class Bag:
    """An open bag: its summary, its topics, and a time-ordered message stream.

    Made by :func:`open_bag`. Messages are deserialised lazily while streaming, so memory
    stays bounded whatever the bag's length.

    Attributes:
        path: The bag as given.
        format: ``ros1``, ``ros2`` (sqlite3 storage) or ``mcap`` (MCAP storage).

    """

    def __init__(self, path: Path, fmt: BagFormat, *, storage: Path, salvage: bool = False) -> None:
        self.path = path
        self.format: BagFormat = fmt
        self._storage = storage
        self._reader: AnyReader | None = None
        self._salvage: _McapSalvage | None = None
        self._topics: dict[str, TopicInfo] | None = None
        self._scanned = False
        if salvage:
            self._salvage = _McapSalvage(storage)
            self._topics = self._scan()
            return
        try:
            reader = AnyReader([path], default_typestore=_default_typestore())
            reader.open()
        except READ_ERRORS as err:
            raise self._damaged(err) from None
        self._reader = reader

    # -- context management -------------------------------------------------------------

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Release the file; the bag cannot be read afterwards. Idempotent."""
        reader, self._reader = self._reader, None
        if reader is not None:
            # A damaged file can fail again while closing; the bag is closed either way.
            with suppress(*READ_ERRORS):
                reader.close()

    # -- summary ------------------------------------------------------------------------

    @property
    def format_label(self) -> str:
        """The container in words, e.g. ``ROS2 bag directory (sqlite3)``."""
        if self.path.is_dir():
            return f'ROS2 bag directory ({"mcap" if self.format == "mcap" else "sqlite3"})'
        return {'ros1': 'ROS1 bag', 'ros2': 'ROS2 sqlite3 file', 'mcap': 'MCAP file'}[self.format]

    @property
    def salvage_note(self) -> str | None:
        """Where a salvaging read stopped, or None (not salvaging, or nothing damaged)."""
        return self._salvage.stop_reason if self._salvage else None

    @property
    def message_count(self) -> int:
        """All messages in the bag (in a salvaged bag: those before the break)."""
        if self._salvage is not None:
            return sum(t.count for t in self.topics.values())
        return self._open_reader().message_count

    @property
    def start_ns(self) -> int | None:
        """Receive time of the first message (ns); None for a bag without messages."""
        if self._salvage is not None:
            firsts = [t.first_ns for t in self.topics.values() if t.first_ns is not None]
            return min(firsts, default=None)
        reader = self._open_reader()
        return reader.start_time if reader.message_count else None

    @property
    def end_ns(self) -> int | None:
        """Receive time of the last message (ns); None for a bag without messages."""
        if self._salvage is not None:
            lasts = [t.last_ns for t in self.topics.values() if t.last_ns is not None]
            return max(lasts, default=None)
        reader = self._open_reader()
        # rosbags reports the end as one nanosecond after the last message.
        return reader.end_time - 1 if reader.message_count else None

    @property
    def duration_s(self) -> float:
        """Seconds between the first and the last message (0 for fewer than two)."""
        start, end = self.start_ns, self.end_ns
        return 0.0 if start is None or end is None else (end - start) / 1e9

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Every topic by name, sorted by name, from the bag's index (cheap).

        Counts come from the index; each image topic's first message is read for its
        encoding, size and frame. First/last times and rates are only known after
        :meth:`scan` (``inspect`` uses it); a salvaged bag is always scanned.

        Raises:
            BagError: The bag is damaged where the first messages are.

        """
        if self._topics is None:
            self._topics = self._index()
        return self._topics

    def scan(self) -> dict[str, TopicInfo]:
        """Every topic with exact first/last receive times and rates: one pass over the bag.

        The pass also proves the bag readable to the end.

        Raises:
            BagError: The bag is damaged somewhere.

        """
        if self._salvage is None and not self._scanned:
            self._topics = self._scan()
            self._scanned = True
        return self.topics

    # -- messages -----------------------------------------------------------------------

    def messages(
        self,
        topics: Iterable[str] | None = None,
        *,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[tuple[str, int, object]]:
        """Stream ``(topic, receive_time_ns, message)`` in receive-time order.

        A salvaged MCAP streams in recorded (file) order instead, which is time order for
        bags written by one recorder.

        Args:
            topics: Only these topics; None for all.
            start_ns: Only messages received at or after this time.
            end_ns: Only messages received before this time (exclusive).

        Raises:
            InputError: A topic is not in the bag.
            BagError: The bag is damaged where the stream reaches.

        """
        # Topics are checked now, not at the first next(): a typo fails where it is made.
        wanted = None if topics is None else self._check_topics(topics)
        return (
            (topic, time_ns, self._deserialize(topic, msgtype, time_ns, raw))
            for topic, msgtype, time_ns, raw in self._raw(wanted, start_ns, end_ns)
        )

    def static_transforms(self, topic: str = '/tf_static') -> StaticTransforms:
        """Every transform published on ``topic`` (empty when the bag has no such topic)."""
        tree = StaticTransforms()
        if topic in self.topics and self.topics[topic].msgtype == TF_MESSAGE:
            for _, _, msg in self.messages([topic]):
                tree.add_message(msg, topic=f'{topic} in {self.path.name}')
        return tree

    # -- internals ----------------------------------------------------------------------

    def _open_reader(self) -> AnyReader:
        if self._reader is None:
            msg = f'{self.path.name} is closed; use it inside its with-block'
            raise RuntimeError(msg)
        return self._reader

    def _check_topics(self, topics: Iterable[str]) -> set[str]:
        wanted = set(topics)
        if missing := sorted(wanted - set(self._topic_types())):
            known = ', '.join(sorted(self._topic_types())) or 'none'
            msg = f'{self.path.name} has no topic {", ".join(missing)}; its topics: {known}'
            raise InputError(msg)
        return wanted

    def _topic_types(self) -> dict[str, str]:
        if self._salvage is not None:
            return {name: t.msgtype for name, t in self.topics.items()}
        reader = self._open_reader()
        return {c.topic: c.msgtype for c in reader.connections}

    def _raw(
        self, topics: set[str] | None, start_ns: int | None, end_ns: int | None
    ) -> Iterator[tuple[str, str, int, bytes]]:
        if self._salvage is not None:
            for topic, msgtype, time_ns, raw in self._salvage.records():
                if topics is not None and topic not in topics:
                    continue
                if (start_ns is not None and time_ns < start_ns) or (
                    end_ns is not None and time_ns >= end_ns
                ):
                    continue
                yield topic, msgtype, time_ns, raw
            return
        reader = self._open_reader()
        conns: list[Connection] = [
            c for c in reader.connections if topics is None or c.topic in topics
        ]
        if topics is not None and not conns:
            return
        stream = reader.messages(conns, start=start_ns, stop=end_ns)
        while True:
            # Only the step into rosbags is guarded: an error in the caller's loop body
            # must not be mistaken for damage.
            try:
                conn, time_ns, raw = next(stream)
            except StopIteration:
                return
            except READ_ERRORS as err:
                raise self._damaged(err) from None
            yield conn.topic, conn.msgtype, time_ns, raw

    def _deserialize(self, topic: str, msgtype: str, time_ns: int, raw: bytes) -> object:
        try:
            if self._salvage is not None:
                return self._salvage.deserialize(raw, msgtype)
            return self._open_reader().deserialize(raw, msgtype)
        except READ_ERRORS as err:
            detail = _describe(err, self.path)
            remedy = _remedy(self.format, self._storage)
            msg = (
                f'{self.path.name}: cannot decode the {msgtype} message on {topic} received at '
                f'{time_ns} ns ({detail}); the bag is corrupt there: {remedy}'
            )
            raise BagError(msg) from None

    def _index(self) -> dict[str, TopicInfo]:
        reader = self._open_reader()
        stats: dict[str, _Stats] = {}
        for conn in reader.connections:
            st = stats.get(conn.topic)
            if st is None:
                st = stats[conn.topic] = _Stats(msgtype=conn.msgtype, first_ns=-1)
            st.count += conn.msgcount
            if conn.msgtype in {IMAGE, COMPRESSED_IMAGE} and st.peek is None:
                for topic, msgtype, time_ns, raw in self._raw({conn.topic}, None, None):
                    st.peek = self._deserialize(topic, msgtype, time_ns, raw)
                    break
        return {name: stats[name].info(name, timed=False) for name in sorted(stats)}

    def _scan(self) -> dict[str, TopicInfo]:
        stats: dict[str, _Stats] = {}
        for topic, msgtype, time_ns, raw in self._raw(None, None, None):
            st = stats.get(topic)
            if st is None:
                st = stats[topic] = _Stats(msgtype=msgtype, first_ns=time_ns)
                if msgtype in {IMAGE, COMPRESSED_IMAGE}:
                    st.peek = self._deserialize(topic, msgtype, time_ns, raw)
            st.count += 1
            st.first_ns = min(st.first_ns, time_ns)
            st.last_ns = max(st.last_ns, time_ns)
        if self._reader is not None:
            # Topics whose connections hold no message are still part of the bag.
            for conn in self._reader.connections:
                stats.setdefault(conn.topic, _Stats(msgtype=conn.msgtype, first_ns=-1))
        return {name: stats[name].info(name) for name in sorted(stats)}

    def _damaged(self, err: BaseException) -> BagError:
        return BagError(_damage_message(self.path, self.format, self._storage, err))


@dataclass
class _Stats:
    msgtype: str
    first_ns: int
    last_ns: int = -1
    count: int = 0
    peek: Any = None

    def info(self, name: str, *, timed: bool = True) -> TopicInfo:
        span_s = (self.last_ns - self.first_ns) / 1e9
        rate = (self.count - 1) / span_s if timed and self.count >= 2 and span_s > 0 else None
        encoding = width = height = frame_id = None
        if (msg := self.peek) is not None:
            frame_id = str(msg.header.frame_id)
            if self.msgtype == IMAGE:
                encoding, width, height = str(msg.encoding), int(msg.width), int(msg.height)
            else:
                encoding = str(msg.format)
        return TopicInfo(
            name=name,
            msgtype=self.msgtype,
            count=self.count,
            first_ns=self.first_ns if timed and self.count else None,
            last_ns=self.last_ns if timed and self.count else None,
            rate_hz=rate,
            encoding=encoding,
            width=width,
            height=height,
            frame_id=frame_id,
        )


# -- identification and error messages --------------------------------------------------


def _identify(path: Path) -> tuple[BagFormat, Path]:
    """The bag's format and the storage file whose bytes decide it; BagError if none."""
    if not path.exists():
        msg = f'{path}: no such file or directory; check the path'
        raise BagError(msg)
    if path.is_dir():
        return _identify_directory(path)
    fmt = _SUFFIX_FORMAT.get(path.suffix)
    if fmt is None:
        msg = f'{path.name}: not a bag (suffix {path.suffix or "none"!r}); {_FOREIGN}'
        raise BagError(msg)
    try:
        with path.open('rb') as f:
            head = f.read(16)
    except OSError as err:
        msg = f'{path}: cannot read it ({err.strerror}); check its permissions'
        raise BagError(msg) from None
    if not head:
        msg = (
            f'{path.name}: empty file (0 bytes); the recording never started or the copy '
            'failed: re-record or copy it again'
        )
        raise BagError(msg)
    expected = _MAGIC[fmt]
    if head.startswith(expected):
        return fmt, path
    if expected.startswith(head):
        msg = f'{path.name}: truncated {_NOUN[fmt]} ({len(head)} bytes); {_remedy(fmt, path)}'
        raise BagError(msg)
    for other, magic in _MAGIC.items():
        if head.startswith(magic):
            msg = (
                f'{path.name}: this is a {_NOUN[other]}, not a {_NOUN[fmt]}; rename it to '
                f'{path.stem}{_SUFFIX[other]}'
            )
            raise BagError(msg)
    msg = f'{path.name}: not a {_NOUN[fmt]} (no {_NOUN[fmt]} header); {_FOREIGN}'
    raise BagError(msg)


def _identify_directory(path: Path) -> tuple[BagFormat, Path]:
    if not (path / 'metadata.yaml').is_file():
        inside = sorted(p.name for p in path.iterdir() if p.suffix in _SUFFIX_FORMAT)
        hint = f' (it holds {", ".join(inside[:3])}: pass one of those)' if inside else ''
        msg = f'{path}: a directory without metadata.yaml is not a ROS2 bag{hint}; {_FOREIGN}'
        raise BagError(msg)
    storage = sorted(path.glob('*.mcap')) or sorted(path.glob('*.db3'))
    if empty := [p.name for p in storage if p.stat().st_size == 0]:
        msg = (
            f'{path.name}: empty storage file {", ".join(empty)} (0 bytes); the recording '
            'never started or the copy failed: re-record or copy it again'
        )
        raise BagError(msg)
    if storage:
        return ('mcap' if storage[0].suffix == '.mcap' else 'ros2'), storage[0]
    return 'ros2', path


def _remedy(fmt: BagFormat, storage: Path) -> str:
    return _REMEDY[fmt].format(file=storage.name)


def _damage_message(path: Path, fmt: BagFormat, storage: Path, err: BaseException) -> str:
    detail = _describe(err, path)
    if path.is_dir() and ('metadata' in detail or 'files are missing' in detail):
        return (
            f'{path.name}: broken ROS2 bag directory ({detail}); restore its metadata.yaml '
            'and storage files, or pass the .db3/.mcap file inside it'
        )
    what = 'corrupt sqlite3 database' if fmt == 'ros2' else f'truncated or corrupt {_NOUN[fmt]}'
    return f'{path.name}: {what} ({detail}); {_remedy(fmt, storage)}'


def _describe(err: BaseException, path: Path) -> str:
    """The cause in a few words a user can act on, one line, without our path in it."""
    text = str(err.args[0]) if len(err.args) == 1 else str(err)
    if isinstance(err, EOFError | struct.error | mcap.exceptions.EndOfFile):
        text = 'unexpected end of data'
    elif isinstance(err, UnicodeDecodeError):
        text = 'garbled text in a record header'
    elif isinstance(err, ZstdError | zstandard.ZstdError) or (
        type(err) is RuntimeError and 'decompress' in text.lower()
    ):
        text = 'a compressed chunk does not decompress'
    elif isinstance(err, OverflowError | MemoryError) or type(err) is ValueError:
        text = 'garbled record length'
    elif isinstance(err, KeyError):
        text = f'garbled message definition (unknown type {text})'
    elif isinstance(err, AssertionError | TypeError | IndexError):
        text = 'inconsistent record structure'
    elif isinstance(err, OSError) and err.strerror:
        text = err.strerror
    lowered = text.lower()
    if 'end magic' in lowered or 'could not be read from file' in lowered:
        text = 'unexpected end of data'
    elif 'missing tables' in lowered:
        text = 'no rosbag2 tables in the database'
    # Paths are shown relative to the bag's folder: the message names the bag already.
    text = text.replace(f'{path.parent}/', '').replace(f'{path.name}: ', '')
    text = text.replace('Cannot open database ', '').strip().rstrip('.')
    line = text.splitlines()[0] if text else type(err).__name__
    return line if len(line) <= 120 else line[:117] + '...'


def _default_typestore() -> Typestore:
    return get_typestore(Stores.ROS2_HUMBLE)


# -- MCAP salvage -----------------------------------------------------------------------


class _McapSalvage:
    """Reads an MCAP front to back without its index, stopping quietly at the break."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.stop_reason: str | None = None
        self._fallback = _default_typestore()
        self._store = get_typestore(Stores.EMPTY)

    def records(self) -> Iterator[tuple[str, str, int, bytes]]:
        """``(topic, msgtype, log_time_ns, cdr)`` of every message before the break."""
        with self.path.open('rb') as f:
            yield from self._records(f)

    def _records(self, f: BinaryIO) -> Iterator[tuple[str, str, int, bytes]]:
        stream = NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False)
        registered: set[int] = set()
        while True:
            # Where the last complete record ended: the break lies after it.
            offset = f.tell()
            try:
                schema, channel, message = next(stream)
                if schema is not None and schema.id not in registered:
                    self._register(schema.name, schema.encoding, schema.data)
                    registered.add(schema.id)
            except StopIteration:
                self.stop_reason = None
                return
            except READ_ERRORS as err:
                self.stop_reason = (
                    f'unreadable from byte {offset} of {self.path.stat().st_size} on '
                    f'({_describe(err, self.path)})'
                )
                return
            msgtype = schema.name if schema is not None else ''
            yield channel.topic, msgtype, message.log_time, message.data

    def _register(self, name: str, encoding: str, data: bytes) -> None:
        if name in self._store.fielddefs:
            return
        if encoding == 'ros2msg' and data:
            typs = get_types_from_msg(data.decode(), name)
        else:
            typs = dict(self._fallback.fielddefs)
        self._store.register({k: v for k, v in typs.items() if k not in self._store.fielddefs})

    def deserialize(self, raw: bytes, msgtype: str) -> object:
        """One CDR message with the types its MCAP schemas define."""
        return self._store.deserialize_cdr(raw, msgtype)
