"""``BagRecorder``: records a loading test into a new rosbag2 bag, crash-safe, with
``rosbags`` (no rclpy).

Format version 9 (Jazzy), MCAP (default) or SQLITE3 storage. It takes the CDR bytes of
a ``raw=True`` rclpy subscription (``write_raw``) or rosbags messages (``write``), and
the bag explains itself: the scenario, the controller parameters and the package
version go into ``metadata.yaml`` ``custom_data`` and, as JSON, onto the latched topic
``/loading_test/metadata`` (std_msgs/String, transient-local).

Crash safety, and why the bag is split into segments. With rosbags 0.11, a process that
writes through ``rosbags.rosbag2.Writer`` and is killed with SIGKILL leaves, in MCAP, an
empty ``.mcap`` and no ``metadata.yaml`` (the open chunk, up to 1 MiB or about a second
of this interface at 2 kHz, and the summary, footer and ``metadata.yaml`` are only
written by ``close()``); in SQLITE3, the schema and no messages plus a hot ``-journal``
(every message sits in one transaction committed by ``close()``, so SQLite rolls them all
back). Neither reindexing nor journal tricks bring back data that never reached the file,
so the recorder splits the bag the way ``ros2 bag record --max-bag-duration`` does:
messages go into a segment that is a complete rosbags bag of its own, under
``<bag>/.recording/``; once its first message is :data:`SEGMENT_DURATION` s old (checked
when idle too) the segment is closed, its storage file moved to ``<bag>/<bag>_<k>.mcap``
(or ``.db3``) and ``metadata.yaml`` rewritten atomically (temporary file +
``os.replace``) to list every closed file. After a SIGKILL the bag therefore opens with
any rosbag2 reader and holds everything written up to at most about one SEGMENT_DURATION
before the kill. The unfinished segment is left in ``.recording/``, ignored by readers
and reported by :func:`ptss_aftc.loading.bag_reader.read_bag` as a warning. A 10 s test
gives about 20 files, which rosbag2 readers treat as a split bag. No ``fsync``: the data
survives a killed process, not a power cut.

On any exception inside ``with BagRecorder(...)``, Ctrl-C's KeyboardInterrupt included,
the queue is stored and the open segment closed normally: the bag is complete (rosbags'
``Writer`` aborts on an exception and leaves no ``metadata.yaml``). Under rclpy SIGINT
and SIGTERM both surface as ``ExternalShutdownException`` from ``spin_once`` (rclpy 7.1,
Jazzy), so a recorder spinning inside the ``with`` block closes cleanly on either; a
plain Python process must turn SIGTERM into an exception itself (by default it ends at
once, losing only the open segment).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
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

from rosbags.interfaces import (Connection, Qos, QosDurability, QosHistory, QosLiveliness,
                                QosReliability, QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.typesys import TypesysError
import yaml

from ptss_aftc.loading.bag_messages import (CUSTOM_DATA_PREFIX, METADATA_TOPIC, STRING, BagError,
                                            absolute_topic, is_cdr, jazzy_typestore, one_line,
                                            self_description, string_msg)
from ptss_aftc.loading.scenarios import Scenario

__all__ = ['SEGMENT_DURATION', 'DRAIN_PAUSE', 'RECORDING_DIR', 'BagRecorder']

_Loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)  # libyaml: metadata.yaml, rewritten
_Dumper = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)  # twice a second, held the GIL in Python
SEGMENT_DURATION = 0.5
"""Age (s, wall clock) of a segment's first message at which the segment is closed."""
DRAIN_PAUSE = 0.005
"""Pause (s) of the idle storage thread: it polls, because a blocking get costs a GIL
handoff per message, which slowed the lockstep graph that records beside it."""

RECORDING_DIR = '.recording'
"""The bag's subdirectory holding the open segment while recording."""

_STORAGE_ERRORS = (WriterError, OSError, sqlite3.Error, KeyError, yaml.YAMLError)
_TOPIC, _MESSAGE, _CLOSE = object(), object(), object()
_NEVER = QosTime(sec=9223372036, nsec=854775807)
_LATCHED_QOS = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
                   _NEVER, _NEVER, QosLiveliness.AUTOMATIC, _NEVER, False)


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

    Topic names are made absolute; times are ns (receive time, recorder's clock). A
    storage failure (disk full...) stops the recording; the next call and close raise it.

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
        self.description = self_description(scenario, parameters)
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
        self._is_open = self._described = False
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
                (self.path / RECORDING_DIR).mkdir()
            except OSError as exc:
                raise BagError(f'cannot create bag {self.path}: {exc.strerror or exc}') from None
            self._is_open = True
            self._thread = threading.Thread(target=self._run, name=f'bag {self.path.name}',
                                            daemon=True)
            self._thread.start()
        self._add(METADATA_TOPIC, STRING, (_LATCHED_QOS,))

    def close(self) -> None:
        """Store what is queued, close the last segment, write metadata.yaml; idempotent.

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
        self._raise_failure()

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
        if not is_cdr(data):
            raise BagError(f'{topic}: not a CDR message (bad encapsulation header)')
        name = absolute_topic(topic)
        with self._lock:
            self._check_writable()
            if name not in self._topics:
                raise BagError(f'{name}: unknown topic; call add_topic first')
            if not self._described:
                self._described = True
                text = json.dumps(self.description)
                self._queue.put((_MESSAGE, absolute_topic(METADATA_TOPIC), int(t_ns), bytes(
                    jazzy_typestore().serialize_cdr(string_msg(text), STRING))))
            self._queue.put((_MESSAGE, name, int(t_ns), bytes(data)))

    def write(self, topic: str, t_ns: int, msg: object) -> None:
        """Serialize a rosbags message with the Jazzy type store and store it.

        Raises:
            BagError: as :meth:`write_raw`, or ``msg`` does not fit the topic's type.
        """
        name = absolute_topic(topic)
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
        name = absolute_topic(topic)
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
        self._raise_failure()

    def _raise_failure(self) -> None:
        if self._failure is not None:
            raise BagError(f'recording {self.path} failed: {one_line(self._failure)}')

    # --- storage thread

    def _run(self) -> None:
        """The storage thread: store queued items, close segments when due."""
        topics: list[_Topic] = []
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                time.sleep(DRAIN_PAUSE)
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
                self._write_metadata()  # again: annotations since the last segment closed
                (self.path / RECORDING_DIR).rmdir()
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
        return self.path / RECORDING_DIR / f'{self.path.name}_{len(self._files)}'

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
        info = yaml.load((seg_dir / 'metadata.yaml').read_text(), Loader=_Loader)[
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
            'version': 9, 'storage_identifier': self.storage.name.lower(),
            'relative_file_paths': [f['path'] for f in self._files],
            'duration': {'nanoseconds': end - start},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': sum(f['message_count'] for f in self._files),
            'topics_with_message_count': [
                {'topic_metadata': meta, 'message_count': self._topic_counts[name]}
                for name, meta in self._topic_metadata.items()],
            'compression_format': '', 'compression_mode': '', 'files': self._files,
            'custom_data': self._custom_data, 'ros_distro': 'rosbags'}}
        tmp = self.path / 'metadata.yaml.tmp'
        tmp.write_text(yaml.dump(doc, Dumper=_Dumper, sort_keys=False), encoding='utf8')
        os.replace(tmp, self.path / 'metadata.yaml')
