"""Reading rosbag2 bags into per-topic time series (numpy arrays), with ``rosbags``.

:func:`read_bag` opens our bags (:mod:`ptss_aftc.loading.bag_writer`) and bags recorded
in the lab with ``ros2 bag record`` (mcap or sqlite3) through
``rosbags.highlevel.AnyReader`` and returns one :class:`TopicSeries` per topic of an
interface (by default the loading test's, :data:`~ptss_aftc.loading.bag_messages.TOPIC_TYPES`).
Topics are matched by relative names (``els/joint_states`` matches ``/els/joint_states``
or ``/<ns>/els/joint_states``). Messages are decoded by
:func:`~ptss_aftc.loading.bag_messages.deserialize_cdr`, which accepts rclpy's trailing
padding; the samples (JointState, Float64, Float64MultiArray) have their fields read
from the bytes with the same checks (:func:`~ptss_aftc.loading.bag_messages.joint_state_fields`
and its siblings), without building a message object for each. Every bad input raises :class:`~ptss_aftc.loading.bag_messages.BagError` with
a one-line message.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import sqlite3
import struct
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection
from rosbags.rosbag2 import ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import TypesysError
import yaml

from ptss_aftc.loading.bag_messages import (CUSTOM_DATA_PREFIX, DIAGNOSTIC_ARRAY, FLOAT64,
                                            FLOAT64_MULTI_ARRAY, JOINT_STATE, METADATA_TOPIC,
                                            STRING, TOPIC_TYPES, BagError, absolute_topic,
                                            deserialize_cdr, float64_multiarray_fields,
                                            float64_value, jazzy_typestore,
                                            joint_state_fields, one_line)
from ptss_aftc.loading.bag_writer import RECORDING_DIR, SEGMENT_DURATION
from ptss_aftc.loading.loop_record import LABEL as LOOP_RECORD_LABEL

__all__ = ['SERIES_TYPES', 'TopicSeries', 'BagData', 'read_bag', 'BagError']

SERIES_TYPES = (JOINT_STATE, FLOAT64, FLOAT64_MULTI_ARRAY, STRING, DIAGNOSTIC_ARRAY)
"""The message types :func:`read_bag` turns into a :class:`TopicSeries`."""


@dataclass(frozen=True)
class TopicSeries:
    """One topic of a bag as arrays, in receive-time order.

    ``receive_ns``: bag (receive) time of each message, ns (int64). ``stamp_ns``: the
    header stamp (ns, int64) for types with a header, else ``None``. ``fields``:
    JointState → 'position' (rad), 'velocity' (rad/s), 'effort' (N·m) of the first
    joint, NaN where the message leaves the sequence empty; Float64 → 'data';
    Float64MultiArray → one array per label of ``layout.dim[0].label``
    (``data0``, ``data1``... without labels), or 'blocks' (one row of values per
    message) for the loop's record (:mod:`~ptss_aftc.loading.loop_record`); String → 'data' (object array of str);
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
    """What :func:`read_bag` found: the interface topics, keyed by their names in the
    interface (default :data:`TOPIC_TYPES`), the self-description (``{}`` for a bag
    that has none), the other topics (name → type) and warnings (e.g. an unfinished
    segment ignored)."""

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
        """The stored scenario description, if any (see :func:`~ptss_aftc.loading.bag_messages.describe_scenario`)."""
        return self.metadata.get('scenario')


def read_bag(path: str | os.PathLike[str], required: Iterable[str] = (),
             topics: Mapping[str, str] = TOPIC_TYPES) -> BagData:
    """Read a rosbag2 bag (directory, or a single .mcap/.db3 file) into arrays.

    ``topics`` is the interface (name → type, the types of :class:`TopicSeries`);
    ``required`` lists names of it that must be present with messages.

    Raises:
        BagError: an interface type without a series form, no such path, not a bag,
            an unfinished or corrupt bag, no messages, a required topic missing or
            empty, an interface topic of another type, an ambiguous topic name, or a
            message that does not decode.
    """
    path = Path(path)
    unknown = sorted({t for t in topics.values() if t not in SERIES_TYPES})
    if unknown:
        raise BagError(f'no time series for type(s) {", ".join(unknown)}; '
                       f'supported: {", ".join(SERIES_TYPES)}')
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
            matched, other = _match_topics(path, reader.connections, topics)
            missing = [n for n in required if n not in matched]
            if missing:
                present = ', '.join(sorted({c.topic for c in reader.connections}))
                raise BagError(f'{path}: missing topic(s) {", ".join(missing)} (has: {present})')
            rows = _collect(path, reader, matched)
    except (AnyReaderError, ReaderError, SerdeError, TypesysError, sqlite3.Error, OSError,
            KeyError, ValueError, struct.error, EOFError) as exc:
        raise BagError(f'{path}: cannot read bag, truncated or corrupt? '
                       f'({type(exc).__name__}: {one_line(exc)})') from None
    empty = [n for n in required if not rows[n][0]]
    if empty:
        raise BagError(f'{path}: topic(s) {", ".join(empty)} hold no messages')
    series = {name: _to_series(path, matched[name][0].topic, topics[name], *rows[name])
              for name in matched if rows[name][0]}
    metadata = _metadata(path, series.get(METADATA_TOPIC), custom)
    start = min(int(s.receive_ns[0]) for s in series.values()) if series else 0
    return BagData(path, series, metadata, other, sum(len(s) for s in series.values()),
                   start, tuple(warnings))


def _inspect_directory(path: Path) -> tuple[dict[str, Any], list[str]]:
    meta_path = path / 'metadata.yaml'
    unfinished = path / RECORDING_DIR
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
        raise BagError(f'{meta_path}: unreadable metadata ({one_line(exc)})') from None
    warnings = []
    if unfinished.exists():
        warnings.append(f'{unfinished}: the recording did not close cleanly; its unfinished '
                        f'last segment (~{SEGMENT_DURATION} s by default) was ignored')
    return custom, warnings


def _match_topics(path: Path, connections: list[Connection], topics: Mapping[str, str]
                  ) -> tuple[dict[str, list[Connection]], dict[str, str]]:
    """Interface name → its connections in the bag, and the other topics (name → type)."""
    by_topic: dict[str, list[Connection]] = {}
    for conn in connections:
        by_topic.setdefault(conn.topic, []).append(conn)
    matched: dict[str, list[Connection]] = {}
    claimed: set[str] = set()
    for name, msgtype in topics.items():
        exact = absolute_topic(name)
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
        recv, stamps, msgs = rows[name]
        recv.append(t_ns)
        # The samples' types as the fields _to_series takes (stamp, first values; the
        # value; the first label and the values), read from the bytes; the full decoder
        # for other types and other bytes.
        if conn.msgtype == JOINT_STATE and (fields := joint_state_fields(raw)) is not None:
            stamps.append(fields[0])
            msgs.append(fields[1:])
            continue
        if conn.msgtype == FLOAT64 and (value := float64_value(raw)) is not None:
            stamps.append(0)
            msgs.append(value)
            continue
        if (conn.msgtype == FLOAT64_MULTI_ARRAY
                and (array := float64_multiarray_fields(raw)) is not None):
            stamps.append(0)
            msgs.append(array)
            continue
        msg = deserialize_cdr(typestore, raw, conn.msgtype, f'{path}: {conn.topic}')
        header = getattr(msg, 'header', None)
        stamps.append(header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
                      if header is not None else 0)
        if conn.msgtype == JOINT_STATE:
            msg = (_first(msg.position), _first(msg.velocity), _first(msg.effort))
        elif conn.msgtype == FLOAT64:
            msg = msg.data
        elif conn.msgtype == FLOAT64_MULTI_ARRAY:
            msg = (msg.layout.dim[0].label if msg.layout.dim else '', msg.data)
        msgs.append(msg)
    for conn in wanted:  # rosbags skips a file's topic whose QoS/type differ from metadata.yaml
        if got[conn.id] < conn.msgcount:
            raise BagError(f'{path}: {conn.topic}: the metadata lists {conn.msgcount} messages '
                           f'but the storage yields {got[conn.id]} (metadata.yaml and storage '
                           'files disagree on its type or QoS)')
    return rows


def _first(seq: Any) -> float:
    return float(seq[0]) if len(seq) else math.nan


def _to_series(path: Path, topic: str, msgtype: str, recv: list[int], stamps: list[int],
               msgs: list[Any]) -> TopicSeries:
    order = np.argsort(np.asarray(recv, dtype=np.int64), kind='stable')
    msgs = [msgs[i] for i in order]
    receive = np.asarray(recv, dtype=np.int64)[order]
    stamp = np.asarray(stamps, dtype=np.int64)[order]
    fields: dict[str, np.ndarray]
    if msgtype == JOINT_STATE:  # msgs: (position, velocity, effort) of the first joint
        fields = {key: np.array([m[i] for m in msgs], dtype=np.float64)
                  for i, key in enumerate(('position', 'velocity', 'effort'))}
    elif msgtype == FLOAT64:    # msgs: the values
        fields = {'data': np.array(msgs, dtype=np.float64)}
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


def _multiarray_fields(path: Path, topic: str, msgs: list[tuple[str, Any]]
                       ) -> dict[str, np.ndarray]:
    """msgs: (the first dimension's label, '' without one; the values) of each."""
    if msgs[0][0] == LOOP_RECORD_LABEL:  # blocks of the loop's record: 'blocks', one row each
        sizes = {len(m[1]) for m in msgs}
        if any(m[0] != LOOP_RECORD_LABEL for m in msgs) or len(sizes) > 1:
            raise BagError(f'{path}: {topic}: loop-record blocks mixed with other arrays or '
                           f'of different sizes ({sorted(sizes)} values)')
        return {'blocks': np.array([m[1] for m in msgs], dtype=np.float64)}
    def labels_of(m: tuple[str, Any]) -> tuple[str, ...]:
        if m[0]:
            return tuple(x.strip() for x in m[0].split(','))
        return tuple(f'data{i}' for i in range(len(m[1])))

    labels = labels_of(msgs[0])
    for i, m in enumerate(msgs):
        if labels_of(m) != labels or len(m[1]) != len(labels):
            raise BagError(f'{path}: {topic}: message {i} has {len(m[1])} values labelled '
                           f'{",".join(labels_of(m))!r}, expected {len(labels)} labelled '
                           f'{",".join(labels)!r}')
    data = np.array([np.asarray(m[1], dtype=np.float64) for m in msgs]).reshape(
        len(msgs), len(labels))
    return {label: data[:, j] for j, label in enumerate(labels)}


def _metadata(path: Path, series: TopicSeries | None, custom: Mapping[str, Any]
              ) -> dict[str, Any]:
    """The self-description: from the metadata topic, else from custom_data; keys that
    only custom_data holds (:meth:`~ptss_aftc.loading.bag_writer.BagRecorder.annotate`) are added either way."""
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
            raise BagError(f'{path}: {series.topic} is not JSON/YAML ({one_line(exc)})') from None
        if not isinstance(doc, dict):
            raise BagError(f'{path}: {series.topic} does not hold a mapping')
        return {**extra, **doc}
    return extra
