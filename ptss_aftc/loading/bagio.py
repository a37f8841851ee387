"""rosbag2 bags of loading tests, written and read with ``rosbags`` (no rclpy).

Writing: :class:`BagRecorder` records the ROS interface of a loading test into a
rosbag2 bag (format version 9, Jazzy) in MCAP (default) or SQLITE3 storage. It takes
the CDR bytes a ``raw=True`` rclpy subscription hands over (:meth:`write_raw`) or
rosbags message objects (:meth:`write`), and makes the bag explain itself: the
scenario, the controller parameters and the package version go both into
``metadata.yaml`` ``custom_data`` and, as JSON, onto the latched topic
``/loading_test/metadata`` (std_msgs/String, transient-local).

Crash safety, and why the bag is split into segments. Measured with rosbags 0.11.9:
a process that wrote 7000 messages over 3.5 s through ``rosbags.rosbag2.Writer`` and
was then killed with SIGKILL left

- MCAP: a 0-byte ``.mcap`` and no ``metadata.yaml``. The writer keeps the open chunk
  (up to 1 MiB, about a second of this interface at 2 kHz) in memory and the file
  behind a user-space buffer; the summary, the footer and ``metadata.yaml`` are only
  written by ``close()``. Nothing was recoverable.
- SQLITE3: the schema and no messages, plus a hot ``-journal``: every message sits in
  one transaction committed by ``close()``, so SQLite rolls them all back.

Neither reindexing nor journal tricks can bring back data that never reached the
file, so the recorder splits the bag the way ``ros2 bag record --max-bag-duration``
does: messages go into a segment that is a complete rosbags bag of its own, written
under ``<bag>/.recording/``; once its first message is :data:`SEGMENT_DURATION` s old
(checked by the recorder's storage thread every 0.1 s, so an idle recorder is
covered too) the segment is closed, its storage file moved to
``<bag>/<bag>_<k>.mcap`` (or ``.db3``) and ``metadata.yaml`` rewritten atomically
(temporary file + ``os.replace``) to list every closed file. After a SIGKILL the bag
therefore opens with any rosbag2 reader and holds everything written up to at most
about 0.6 s before the kill (the last message kept was 0.04 and 0.09 s old in two
trial kills); closing a segment took 20-45 ms of the storage thread. The unfinished
segment is left in ``.recording/``, ignored by readers and reported by
:func:`read_bag` as a warning. A 10 s test gives about 20 files, which rosbag2
readers treat as a split bag. No ``fsync``: the data survives a killed process, not
a power cut.

On any exception inside ``with BagRecorder(...)``, KeyboardInterrupt from Ctrl-C
included, the queued messages are stored and the open segment is closed normally, so
the bag is complete (rosbags' own ``Writer`` aborts on an exception and leaves no
``metadata.yaml``). Under rclpy both SIGINT and SIGTERM surface as
``ExternalShutdownException`` from ``spin_once`` (measured with rclpy 7.1.6), so a
recorder spinning inside the ``with`` block closes cleanly on either; a plain Python
process must turn SIGTERM into an exception itself (by default SIGTERM ends it at
once, which then loses only the open segment).

Reading: :func:`read_bag` opens our bags and bags recorded in the lab with
``ros2 bag record`` (mcap or sqlite3) through ``rosbags.highlevel.AnyReader`` and
returns per-topic numpy arrays. Topics are matched by the interface's relative names
(``els/joint_states`` matches ``/els/joint_states`` or ``/<ns>/els/joint_states``).
Messages are decoded tolerating up to 8 trailing bytes: ``rclpy.serialization.
serialize_message`` pads a message that ends in an empty float64 sequence (a
JointState with empty effort) with 4 bytes of garbage past the size rosbags' strict
decoder accepts, so bytes from a tool that serialized with rclpy would not read.
(The wire bytes of a ``raw=True`` subscription, which ``ros2 bag record`` stores, were
the exact size in the same measurement: 64 bytes against serialize_message's 68.) Every bad input raises :class:`BagError`
with a one-line message.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import cache
import json
import math
import os
from pathlib import Path
import queue
import shutil
import sqlite3
import struct
import threading
import time
from types import TracebackType
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import ReaderError, StoragePlugin, Writer, WriterError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_typestore
from rosbags.typesys.store import Typestore
import yaml

from ptss_aftc.errors import PtssError
from ptss_aftc import __version__
from ptss_aftc.loading.scenarios import Scenario, Sine

JOINT_STATE = 'sensor_msgs/msg/JointState'
FLOAT64 = 'std_msgs/msg/Float64'
FLOAT64_MULTI_ARRAY = 'std_msgs/msg/Float64MultiArray'
STRING = 'std_msgs/msg/String'
DIAGNOSTIC_ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'

METADATA_TOPIC = 'loading_test/metadata'

TOPIC_TYPES: dict[str, str] = {
    'els/joint_states': JOINT_STATE,
    'actuator/command': FLOAT64,
    'load/torque_reference': FLOAT64,
    'els/motor_voltage': FLOAT64,
    'actuator/joint_states': JOINT_STATE,
    'aftc/internal': FLOAT64_MULTI_ARRAY,
    '/diagnostics': DIAGNOSTIC_ARRAY,
    METADATA_TOPIC: STRING,
}
"""The loading-test interface: name (relative unless it starts with '/') → type."""

SEGMENT_DURATION = 0.5
"""Age (s, wall clock) of a segment's first message at which the segment is closed."""

CUSTOM_DATA_PREFIX = 'ptss_aftc.'
_RECORDING_DIR = '.recording'
_MAX_TRAILING_BYTES = 8
_STORAGE_ERRORS = (WriterError, OSError, sqlite3.Error, KeyError, yaml.YAMLError)
_TOPIC, _MESSAGE, _CLOSE = object(), object(), object()
_NEVER = QosTime(sec=9223372036, nsec=854775807)
_LATCHED_QOS = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE,
                   QosDurability.TRANSIENT_LOCAL, _NEVER, _NEVER, QosLiveliness.AUTOMATIC,
                   _NEVER, False)


class BagError(PtssError):
    """A bag that cannot be written or read as asked; the message is one line."""


@cache
def jazzy_typestore() -> Typestore:
    """The rosbags type store of the ROS 2 Jazzy message types."""
    return get_typestore(Stores.ROS2_JAZZY)


# --- messages -----------------------------------------------------------------

def _header(stamp_ns: int) -> object:
    types = jazzy_typestore().types
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id='')


def float64_msg(value: float) -> object:
    """A std_msgs/Float64 rosbags message holding ``value`` (SI unit of the topic)."""
    return jazzy_typestore().types[FLOAT64](data=float(value))


def joint_state_msg(stamp_ns: int, name: str, position: float | None = None,
                    velocity: float | None = None, effort: float | None = None) -> object:
    """A one-joint sensor_msgs/JointState rosbags message.

    ``stamp_ns`` is the sample time (ns); position (rad), velocity (rad/s) and effort
    (N·m) left as ``None`` become empty sequences, as a publisher that does not
    measure them sends.
    """
    def seq(v: float | None) -> np.ndarray:
        return np.array([] if v is None else [float(v)], dtype=np.float64)

    return jazzy_typestore().types[JOINT_STATE](
        header=_header(stamp_ns), name=[name], position=seq(position), velocity=seq(velocity),
        effort=seq(effort))


def float64_multiarray_msg(labels: Iterable[str], values: Iterable[float]) -> object:
    """A std_msgs/Float64MultiArray with ``layout.dim[0].label`` = comma-joined labels.

    Raises:
        BagError: a label holds a comma, or the counts of labels and values differ.
    """
    labels, data = list(labels), np.asarray(list(values), dtype=np.float64)
    if any(',' in x for x in labels) or len(labels) != data.size:
        raise BagError(f'need one comma-free label per value, got {len(labels)} labels '
                       f'for {data.size} values')
    types = jazzy_typestore().types
    dim = types['std_msgs/msg/MultiArrayDimension'](
        label=','.join(labels), size=data.size, stride=data.size)
    layout = types['std_msgs/msg/MultiArrayLayout'](dim=[dim], data_offset=0)
    return types[FLOAT64_MULTI_ARRAY](layout=layout, data=data)


def string_msg(text: str) -> object:
    """A std_msgs/String rosbags message."""
    return jazzy_typestore().types[STRING](data=text)


# --- self-description ---------------------------------------------------------

def describe_scenario(scenario: Scenario) -> dict[str, Any]:
    """The facts of a scenario a report needs, as plain data.

    ``period`` is the t_p of eF (s); ``frequency`` (Hz) is present when the test signal
    (the torque reference, or the actuator command if the reference follows it or is
    zero) is a single sine.
    """
    out: dict[str, Any] = {
        'name': scenario.name, 'description': scenario.description,
        'duration': scenario.duration, 'period': scenario.period,
        'fixed_shaft': scenario.fixed_shaft, 'gradient': scenario.gradient,
    }
    signal = scenario.reference if type(scenario.reference) is Sine else scenario.theta_d_signal
    if type(signal) is Sine:
        out['frequency'] = signal.frequency
    return out


def _self_description(scenario: Scenario | Mapping[str, Any] | None,
                      parameters: Mapping[str, Any] | None) -> dict[str, Any]:
    if isinstance(scenario, Scenario):
        scenario = describe_scenario(scenario)
    doc = {'package': 'ptss_aftc', 'package_version': __version__,
           'scenario': dict(scenario) if scenario is not None else None,
           'controller_parameters': dict(parameters) if parameters is not None else None}
    try:
        json.dumps(doc, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise BagError(f'scenario and parameters must be finite JSON data: {exc}') from None
    return doc


# --- writing ------------------------------------------------------------------

@dataclass
class _Topic:
    name: str
    msgtype: str
    msgdef: str
    rihs01: str
    qos: tuple[Qos, ...] = ()


class BagRecorder:
    """Record a loading test into a new rosbag2 bag, crash-safe (see module docstring).

    Use as a context manager; the methods are thread-safe and never touch the disk
    themselves: messages are queued to one storage thread (rosbags' SQLite connection
    is bound to the thread that opened it), which also closes segments when they are
    due, so a 2 kHz subscription callback is not held up by a segment change::

        with BagRecorder('run1', scenario=get_scenario('static_1hz'),
                         parameters={'controller': 'aftc', 'k1': 0.1}) as bag:
            bag.add_topic('/els/joint_states', JOINT_STATE)
            bag.write_raw('/els/joint_states', t_ns, cdr_bytes)

    Topic names without a leading '/' are made absolute. Times are ns (the receive
    time of the message on the recorder's clock). A storage failure (disk full...)
    stops the recording; the next call and :meth:`close` raise it as a BagError.

    Raises:
        BagError: the path exists, the storage or segment duration is invalid, or the
            scenario/parameters are not finite JSON data.
    """

    def __init__(self, path: str | os.PathLike[str], *,
                 storage: StoragePlugin | str = StoragePlugin.MCAP,
                 scenario: Scenario | Mapping[str, Any] | None = None,
                 parameters: Mapping[str, Any] | None = None,
                 segment_duration: float = SEGMENT_DURATION) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'{self.path} exists already; not overwriting')
        try:
            self.storage = (storage if isinstance(storage, StoragePlugin)
                            else StoragePlugin[str(storage).upper()])
        except KeyError:
            raise BagError(f'unknown storage {storage!r}; use mcap or sqlite3') from None
        if not (math.isfinite(segment_duration) and segment_duration > 0.0):
            raise BagError(f'segment_duration must be a finite number > 0 s, '
                           f'got {segment_duration!r}')
        self.segment_duration = float(segment_duration)
        self.description = _self_description(scenario, parameters)
        self.message_count = 0
        """Messages stored so far (the self-description included); final after close."""
        self._custom_data = {
            f'{CUSTOM_DATA_PREFIX}{k}': v if isinstance(v, str) else json.dumps(v)
            for k, v in self.description.items()}
        self._topics: dict[str, _Topic] = {}
        self._lock = threading.Lock()
        self._queue: queue.SimpleQueue[tuple[Any, ...]] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._failure: BaseException | None = None
        self._is_open = False
        self._described = False
        # State of the storage thread only:
        self._segment: Writer | None = None
        self._segment_conns: dict[str, Connection] = {}
        self._segment_messages = 0
        self._segment_started = 0.0
        self._files: list[dict[str, Any]] = []
        self._topic_metadata: dict[str, dict[str, Any]] = {}
        self._topic_counts: dict[str, int] = {}

    def __enter__(self) -> BagRecorder:
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def open(self) -> None:
        """Create the bag directory and start the storage thread.

        Raises:
            BagError: already open, or the directory cannot be created.
        """
        with self._lock:
            if self._is_open or self._thread is not None:
                raise BagError(f'{self.path} was opened already')
            try:
                self.path.mkdir(parents=True)
                (self.path / _RECORDING_DIR).mkdir()
            except OSError as exc:
                raise BagError(f'cannot create bag {self.path}: {exc.strerror or exc}') from None
            self._is_open = True
            self._thread = threading.Thread(target=self._run, name=f'bag {self.path.name}',
                                            daemon=True)
            self._thread.start()
        self._add(METADATA_TOPIC, STRING, (_LATCHED_QOS,))

    def close(self) -> None:
        """Store what is queued, close the last segment, write the final metadata.yaml.

        Idempotent.

        Raises:
            BagError: the storage failed during the recording or while closing.
        """
        with self._lock:
            if not self._is_open:
                return
            self._is_open = False
            self._queue.put((_CLOSE,))
        assert self._thread is not None
        self._thread.join()
        if self._failure is not None:
            raise BagError(f'recording {self.path} failed: {_one_line(self._failure)}')

    def annotate(self, key: str, value: Any) -> None:
        """Add ``key`` (finite JSON data) to the bag's description in metadata.yaml's
        custom_data, written when the bag closes (what is known only at the end of a
        test: its window, its validity). :func:`read_bag` merges it into ``metadata``.

        Raises:
            BagError: the bag is not open, or the value is not finite JSON data.
        """
        try:
            text = json.dumps(value, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise BagError(f'{key}: not finite JSON data ({exc})') from None
        with self._lock:
            if not self._is_open:
                raise BagError(f'{self.path} is not open')
            # A new dict, not an update: the storage thread may be iterating the old one.
            self._custom_data = {**self._custom_data, f'{CUSTOM_DATA_PREFIX}{key}': text}

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Declare a topic of type ``msgtype`` (e.g. 'sensor_msgs/msg/JointState').

        Raises:
            BagError: bag not open, unknown type, or the topic exists with another type.
        """
        self._add(topic, msgtype, ())

    def write_raw(self, topic: str, t_ns: int, data: bytes | bytearray | memoryview) -> None:
        """Store the CDR bytes of one message (e.g. from a ``raw=True`` subscription).

        Raises:
            BagError: unknown topic, bag not open, bytes that are not CDR, or an
                earlier storage failure.
        """
        if len(data) < 4 or bytes(data[:2]) not in (b'\x00\x00', b'\x00\x01'):
            raise BagError(f'{topic}: not a CDR message (bad encapsulation header)')
        name = _absolute(topic)
        with self._lock:
            self._check_writable()
            if name not in self._topics:
                raise BagError(f'{name}: unknown topic; call add_topic first')
            if not self._described:
                self._described = True
                text = json.dumps(self.description)
                self._queue.put((_MESSAGE, _absolute(METADATA_TOPIC), int(t_ns), bytes(
                    jazzy_typestore().serialize_cdr(string_msg(text), STRING))))
            self._queue.put((_MESSAGE, name, int(t_ns), bytes(data)))

    def write(self, topic: str, t_ns: int, msg: object) -> None:
        """Serialize a rosbags message with the Jazzy type store and store it.

        Raises:
            BagError: as :meth:`write_raw`, or ``msg`` does not fit the topic's type.
        """
        name = _absolute(topic)
        info = self._topics.get(name)
        if info is None:
            raise BagError(f'{name}: unknown topic; call add_topic first')
        try:
            data = jazzy_typestore().serialize_cdr(msg, info.msgtype)
        except (AttributeError, TypeError, ValueError, struct.error) as exc:
            raise BagError(f'{name}: cannot serialize as {info.msgtype}: {exc}') from None
        self.write_raw(name, t_ns, data)

    # --- caller side

    def _add(self, topic: str, msgtype: str, qos: tuple[Qos, ...]) -> None:
        name = _absolute(topic)
        try:
            msgdef, _ = jazzy_typestore().generate_msgdef(msgtype, ros_version=2)
            rihs01 = jazzy_typestore().hash_rihs01(msgtype)
        except (KeyError, TypesysError):
            raise BagError(f'{name}: unknown message type {msgtype!r}') from None
        with self._lock:
            self._check_writable()
            known = self._topics.get(name)
            if known is not None:
                if known.msgtype != msgtype:
                    raise BagError(f'{name}: already added as {known.msgtype}, not {msgtype}')
                return
            info = _Topic(name, msgtype, msgdef, rihs01, qos)
            self._topics[name] = info
            self._queue.put((_TOPIC, info))

    def _check_writable(self) -> None:
        if not self._is_open:
            raise BagError(f'bag {self.path} is not open')
        if self._failure is not None:
            raise BagError(f'recording {self.path} failed: {_one_line(self._failure)}')

    # --- storage thread

    def _run(self) -> None:
        """The storage thread: store queued items, close segments when due."""
        topics: list[_Topic] = []
        while True:
            try:
                item = self._queue.get(timeout=self.segment_duration / 5.0)
            except queue.Empty:
                item = (None,)
            if item[0] is _CLOSE:
                self._close_storage(topics)
                return
            if self._failure is not None:
                continue
            try:
                if item[0] is _TOPIC:
                    topics.append(item[1])
                    if self._segment is not None:
                        self._connect(item[1])
                elif item[0] is _MESSAGE:
                    self._store(topics, *item[1:])
                if (self._segment is not None and self._segment_messages
                        and time.monotonic() - self._segment_started >= self.segment_duration):
                    self._finish_segment()
            except _STORAGE_ERRORS as exc:
                self._failure = exc

    def _close_storage(self, topics: list[_Topic]) -> None:
        try:
            if self._failure is None:
                if self._segment is None and not self._files:
                    self._open_segment(topics)
                if self._segment is not None and (self._segment_messages or not self._files):
                    self._finish_segment()
            if self._segment is not None:
                self._segment.close()
                self._segment = None
                shutil.rmtree(self._segment_dir())
            if self._failure is None:
                (self.path / _RECORDING_DIR).rmdir()
        except _STORAGE_ERRORS as exc:
            self._failure = self._failure or exc

    def _store(self, topics: list[_Topic], name: str, t_ns: int, data: bytes) -> None:
        if self._segment is None:
            self._open_segment(topics)
        assert self._segment is not None
        if not self._segment_messages:
            self._segment_started = time.monotonic()
        self._segment.write(self._segment_conns[name], t_ns, data)
        self._segment_messages += 1
        self.message_count += 1

    def _segment_dir(self) -> Path:
        return self.path / _RECORDING_DIR / f'{self.path.name}_{len(self._files)}'

    def _open_segment(self, topics: list[_Topic]) -> None:
        writer = Writer(self._segment_dir(), version=9, storage_plugin=self.storage)
        for key, value in self._custom_data.items():
            writer.set_custom_data(key, value)
        writer.open()
        self._segment, self._segment_conns, self._segment_messages = writer, {}, 0
        for info in topics:
            self._connect(info)

    def _connect(self, info: _Topic) -> None:
        assert self._segment is not None
        self._segment_conns[info.name] = self._segment.add_connection(
            info.name, info.msgtype, msgdef=info.msgdef, rihs01=info.rihs01,
            offered_qos_profiles=list(info.qos))

    def _finish_segment(self) -> None:
        """Close the open segment, move its file into the bag, rewrite metadata.yaml."""
        assert self._segment is not None
        seg_dir = self._segment_dir()
        writer, self._segment = self._segment, None
        writer.close()
        info = yaml.safe_load((seg_dir / 'metadata.yaml').read_text())[
            'rosbag2_bagfile_information']
        file_entry = info['files'][0]
        os.replace(seg_dir / file_entry['path'], self.path / file_entry['path'])
        shutil.rmtree(seg_dir)
        if file_entry['message_count'] == 0:
            file_entry['starting_time']['nanoseconds_since_epoch'] = 0
        self._files.append(file_entry)
        for topic in info['topics_with_message_count']:
            name = topic['topic_metadata']['name']
            self._topic_metadata.setdefault(name, topic['topic_metadata'])
            self._topic_counts[name] = self._topic_counts.get(name, 0) + topic['message_count']
        self._write_metadata()

    def _write_metadata(self) -> None:
        used = [f for f in self._files if f['message_count']]
        start = min((f['starting_time']['nanoseconds_since_epoch'] for f in used), default=0)
        end = max((f['starting_time']['nanoseconds_since_epoch'] + f['duration']['nanoseconds']
                   for f in used), default=0)
        doc = {'rosbag2_bagfile_information': {
            'version': 9,
            'storage_identifier': self.storage.name.lower(),
            'relative_file_paths': [f['path'] for f in self._files],
            'duration': {'nanoseconds': end - start},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': sum(f['message_count'] for f in self._files),
            'topics_with_message_count': [
                {'topic_metadata': meta, 'message_count': self._topic_counts[name]}
                for name, meta in self._topic_metadata.items()],
            'compression_format': '',
            'compression_mode': '',
            'files': self._files,
            'custom_data': self._custom_data,
            'ros_distro': 'rosbags',
        }}
        tmp = self.path / 'metadata.yaml.tmp'
        tmp.write_text(yaml.safe_dump(doc, sort_keys=False), encoding='utf8')
        os.replace(tmp, self.path / 'metadata.yaml')


def _absolute(topic: str) -> str:
    return topic if topic.startswith('/') else f'/{topic}'


# --- reading ------------------------------------------------------------------

@dataclass(frozen=True)
class TopicSeries:
    """One topic of a bag as arrays, in receive-time order.

    ``receive_ns``: bag (receive) time of each message, ns (int64). ``stamp_ns``: the
    header stamp (ns, int64) for types with a header, else ``None``. ``fields``:
    JointState → 'position' (rad), 'velocity' (rad/s), 'effort' (N·m) of the first
    joint, NaN where the message leaves the sequence empty; Float64 → 'data';
    Float64MultiArray → one array per label of ``layout.dim[0].label``
    (``data0``, ``data1``... without labels); String → 'data' (object array of str);
    DiagnosticArray → 'level', the highest status level of each message, and the
    controller's 'trip_cause', 'trip_detail', 'trips', 'tripped_ticks'
    (``_controller_fields``).
    """

    topic: str
    msgtype: str
    receive_ns: np.ndarray
    stamp_ns: np.ndarray | None
    fields: Mapping[str, np.ndarray]

    def __len__(self) -> int:
        return int(self.receive_ns.size)


@dataclass(frozen=True)
class BagData:
    """What :func:`read_bag` found: the interface topics, keyed by their names in
    :data:`TOPIC_TYPES`, the self-description (``{}`` for a bag that has none), the
    other topics (name → type) and warnings (e.g. an unfinished segment ignored)."""

    path: Path
    series: Mapping[str, TopicSeries]
    metadata: Mapping[str, Any]
    other_topics: Mapping[str, str]
    message_count: int
    start_ns: int
    warnings: tuple[str, ...] = field(default=())

    def topic(self, name: str) -> TopicSeries:
        """The series of interface topic ``name``.

        Raises:
            BagError: the bag has no such topic.
        """
        try:
            return self.series[name]
        except KeyError:
            raise BagError(f'{self.path}: no topic {name} (has: '
                           f'{", ".join(sorted(self.series)) or "none"})') from None

    @property
    def scenario(self) -> Mapping[str, Any] | None:
        """The stored scenario description, if any (see :func:`describe_scenario`)."""
        return self.metadata.get('scenario')


def read_bag(path: str | os.PathLike[str], required: Iterable[str] = ()) -> BagData:
    """Read a rosbag2 bag (directory, or a single .mcap/.db3 file) into arrays.

    ``required`` lists interface topic names that must be present with messages.

    Raises:
        BagError: no such path, not a bag, an unfinished or corrupt bag, no messages,
            a required topic missing or empty, an interface topic of another type, an
            ambiguous topic name, or a message that does not decode.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f'no bag at {path}')
    warnings: list[str] = []
    custom: dict[str, Any] = {}
    if path.is_dir():
        custom, warnings = _inspect_directory(path)
    try:
        with AnyReader([path], default_typestore=jazzy_typestore()) as reader:
            if reader.message_count == 0:
                raise BagError(f'{path}: the bag holds no messages')
            matched, other = _match_topics(path, reader.connections)
            missing = [n for n in required if n not in matched]
            if missing:
                present = ', '.join(sorted({c.topic for c in reader.connections}))
                raise BagError(f'{path}: missing topic(s) {", ".join(missing)} (has: {present})')
            rows = _collect(path, reader, matched)
    except (AnyReaderError, ReaderError, SerdeError, TypesysError, sqlite3.Error, OSError,
            KeyError, ValueError, struct.error, EOFError) as exc:
        raise BagError(f'{path}: cannot read bag, truncated or corrupt? '
                       f'({type(exc).__name__}: {_one_line(exc)})') from None
    empty = [n for n in required if not rows[n][0]]
    if empty:
        raise BagError(f'{path}: topic(s) {", ".join(empty)} hold no messages')
    series = {name: _to_series(path, matched[name][0].topic, TOPIC_TYPES[name], *rows[name])
              for name in matched if rows[name][0]}
    metadata = _metadata(path, series.get(METADATA_TOPIC), custom)
    start = min(int(s.receive_ns[0]) for s in series.values()) if series else 0
    return BagData(path, series, metadata, other, sum(len(s) for s in series.values()),
                   start, tuple(warnings))


def _one_line(exc: BaseException) -> str:
    return ' '.join(str(exc).split()) or type(exc).__name__


def _inspect_directory(path: Path) -> tuple[dict[str, Any], list[str]]:
    meta_path = path / 'metadata.yaml'
    unfinished = path / _RECORDING_DIR
    if not meta_path.exists():
        if unfinished.exists():
            raise BagError(f'{path}: no metadata.yaml: the recording was stopped before its '
                           f'first segment closed ({SEGMENT_DURATION} s)')
        raise BagError(f'{path}: not a rosbag2 bag (no metadata.yaml); if `ros2 bag record` '
                       f'was killed, run `ros2 bag reindex {path}` first')
    try:
        info = yaml.safe_load(meta_path.read_text(encoding='utf8'))['rosbag2_bagfile_information']
        custom = dict(info.get('custom_data') or {})
    except (OSError, yaml.YAMLError, TypeError, KeyError, AttributeError, ValueError) as exc:
        raise BagError(f'{meta_path}: unreadable metadata ({_one_line(exc)})') from None
    warnings = []
    if unfinished.exists():
        warnings.append(f'{unfinished}: the recording did not close cleanly; its unfinished '
                        f'last segment (~{SEGMENT_DURATION} s by default) was ignored')
    return custom, warnings


def _match_topics(path: Path, connections: list[Connection]
                  ) -> tuple[dict[str, list[Connection]], dict[str, str]]:
    """Interface name → its connections in the bag, and the other topics (name → type)."""
    by_topic: dict[str, list[Connection]] = {}
    for conn in connections:
        by_topic.setdefault(conn.topic, []).append(conn)
    matched: dict[str, list[Connection]] = {}
    claimed: set[str] = set()
    for name, msgtype in TOPIC_TYPES.items():
        exact = _absolute(name)
        if exact in by_topic:
            hits = [exact]
        elif name.startswith('/'):
            hits = []
        else:
            hits = [t for t in by_topic if t.endswith(f'/{name}')]
        if len(hits) > 1:
            raise BagError(f'{path}: topic {name} is ambiguous: {", ".join(sorted(hits))}')
        if not hits:
            continue
        conns = by_topic[hits[0]]
        wrong = sorted({c.msgtype for c in conns if c.msgtype != msgtype})
        if wrong:
            raise BagError(f'{path}: topic {hits[0]} has type {", ".join(wrong)}, '
                           f'expected {msgtype}')
        matched[name] = conns
        claimed.add(hits[0])
    other = {t: c[0].msgtype for t, c in by_topic.items() if t not in claimed}
    return matched, other


_Rows = tuple[list[int], list[int], list[object]]


def _collect(path: Path, reader: AnyReader, matched: dict[str, list[Connection]]
             ) -> dict[str, _Rows]:
    rows: dict[str, _Rows] = {name: ([], [], []) for name in matched}
    name_of = {conn.id: name for name, conns in matched.items() for conn in conns}
    wanted = [c for conns in matched.values() for c in conns]
    typestore = reader.typestore
    got = dict.fromkeys(name_of, 0)
    for conn, t_ns, raw in reader.messages(connections=wanted):
        name = name_of[conn.id]
        got[conn.id] += 1
        msg = _deserialize(path, typestore, raw, conn.msgtype, conn.topic)
        recv, stamps, msgs = rows[name]
        recv.append(t_ns)
        header = getattr(msg, 'header', None)
        stamps.append(header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
                      if header is not None else 0)
        msgs.append(msg)
    for conn in wanted:  # rosbags skips a file's topic whose QoS/type differ from metadata.yaml
        if got[conn.id] < conn.msgcount:
            raise BagError(f'{path}: {conn.topic}: the metadata lists {conn.msgcount} messages '
                           f'but the storage yields {got[conn.id]} (metadata.yaml and storage '
                           'files disagree on its type or QoS)')
    return rows


def _deserialize(path: Path, typestore: Typestore, raw: bytes | memoryview, msgtype: str,
                 topic: str) -> Any:
    """Decode CDR, tolerating the trailing padding rclpy/Fast DDS add (module docstring)."""
    if len(raw) < 4 or bytes(raw[:2]) not in (b'\x00\x00', b'\x00\x01'):
        raise BagError(f'{path}: {topic}: a message is not CDR (bad encapsulation header)')
    msgdef = typestore.get_msgdef(msgtype)
    func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
    try:
        msg, pos = func(memoryview(raw)[4:], 0, msgdef.cls, typestore)
    except (struct.error, UnicodeDecodeError, ValueError, IndexError) as exc:
        raise BagError(f'{path}: {topic}: a message does not decode as {msgtype} '
                       f'({_one_line(exc)})') from None
    if len(raw) - 4 - pos > _MAX_TRAILING_BYTES:
        raise BagError(f'{path}: {topic}: a message is {len(raw) - 4 - pos} bytes longer '
                       f'than a {msgtype}')
    return msg


def _first(seq: Any) -> float:
    return float(seq[0]) if len(seq) else math.nan


def _to_series(path: Path, topic: str, msgtype: str, recv: list[int], stamps: list[int],
               msgs: list[Any]) -> TopicSeries:
    order = np.argsort(np.asarray(recv, dtype=np.int64), kind='stable')
    msgs = [msgs[i] for i in order]
    receive = np.asarray(recv, dtype=np.int64)[order]
    stamp = np.asarray(stamps, dtype=np.int64)[order]
    fields: dict[str, np.ndarray]
    if msgtype == JOINT_STATE:
        fields = {key: np.array([_first(getattr(m, key)) for m in msgs])
                  for key in ('position', 'velocity', 'effort')}
    elif msgtype == FLOAT64:
        fields = {'data': np.array([m.data for m in msgs], dtype=np.float64)}
    elif msgtype == FLOAT64_MULTI_ARRAY:
        fields = _multiarray_fields(path, topic, msgs)
    elif msgtype == STRING:
        fields = {'data': np.array([m.data for m in msgs], dtype=object)}
    else:
        fields = {'level': np.array([max((int(s.level) for s in m.status), default=0)
                                     for m in msgs], dtype=np.float64),
                  **_controller_fields(msgs)}
    has_header = msgtype in (JOINT_STATE, DIAGNOSTIC_ARRAY)
    return TopicSeries(topic, msgtype, receive, stamp if has_header else None, fields)


def _controller_fields(msgs: list[Any]) -> dict[str, np.ndarray]:
    """The controller's trip state of each DiagnosticArray, from its first status that
    carries a ``trip_cause`` value (the controller node's): 'trip_cause', 'trip_detail'
    (object arrays of str, '' in messages without such a status), 'trips' and
    'tripped_ticks' (cumulative counts, NaN without)."""
    cause, detail, trips, tripped = [], [], [], []
    for m in msgs:
        values: dict[str, str] = {}
        for st in m.status:
            kv = {x.key: x.value for x in st.values}
            if 'trip_cause' in kv:
                values = kv
                break
        cause.append(values.get('trip_cause', ''))
        detail.append(values.get('trip_detail', ''))
        for out, key in ((trips, 'trips'), (tripped, 'tripped_ticks')):
            try:
                out.append(float(values[key]))
            except (KeyError, ValueError):
                out.append(math.nan)
    return {'trip_cause': np.array(cause, dtype=object),
            'trip_detail': np.array(detail, dtype=object),
            'trips': np.array(trips, dtype=np.float64),
            'tripped_ticks': np.array(tripped, dtype=np.float64)}


def _multiarray_fields(path: Path, topic: str, msgs: list[Any]) -> dict[str, np.ndarray]:
    def labels_of(m: Any) -> tuple[str, ...]:
        if m.layout.dim and m.layout.dim[0].label:
            return tuple(x.strip() for x in m.layout.dim[0].label.split(','))
        return tuple(f'data{i}' for i in range(len(m.data)))

    labels = labels_of(msgs[0])
    for i, m in enumerate(msgs):
        if labels_of(m) != labels or len(m.data) != len(labels):
            raise BagError(f'{path}: {topic}: message {i} has {len(m.data)} values labelled '
                           f'{",".join(labels_of(m))!r}, expected {len(labels)} labelled '
                           f'{",".join(labels)!r}')
    data = np.array([np.asarray(m.data, dtype=np.float64) for m in msgs]).reshape(
        len(msgs), len(labels))
    return {label: data[:, j] for j, label in enumerate(labels)}


def _metadata(path: Path, series: TopicSeries | None, custom: Mapping[str, Any]
              ) -> dict[str, Any]:
    """The self-description: from the metadata topic, else from custom_data; keys that
    only custom_data holds (:meth:`BagRecorder.annotate`) are added either way."""
    extra = {}
    for key, value in custom.items():
        if key.startswith(CUSTOM_DATA_PREFIX):
            try:
                extra[key[len(CUSTOM_DATA_PREFIX):]] = yaml.safe_load(value)
            except yaml.YAMLError:
                extra[key[len(CUSTOM_DATA_PREFIX):]] = value
    if series is not None:
        try:
            doc = yaml.safe_load(series.fields['data'][0])
        except yaml.YAMLError as exc:
            raise BagError(f'{path}: {series.topic} is not JSON/YAML ({_one_line(exc)})') from None
        if not isinstance(doc, dict):
            raise BagError(f'{path}: {series.topic} does not hold a mapping')
        return {**extra, **doc}
    return extra
