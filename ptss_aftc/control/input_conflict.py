"""A second publisher on the torque loop's inputs, ROS-free: what is known of it
(:class:`InputConflict`) and what the loop does about it (the ``input_conflict``
parameter, :data:`MODES`).

Two rigs on one ROS domain, or a rig and a tool (``ros2 topic pub``), interleave
their messages on an input topic; a law fed both acts on a signal that is neither.
Three things show it, each cheap enough for where it runs:

* the number of publishers matched to the controller's subscription when a message
  arrives (the node passes it; ``Subscription.get_publisher_count``, a cheap call). It
  counts the new writer before that writer's first message is handed to the
  subscription, so once it says two, no message of either reaches the law;
* the publishers the ROS graph lists, with their node names and gids, from the
  node's graph check every few tenths of a second, away from the loop: they name
  the publishers, and they show an extra publisher that sends nothing;
* on els/joint_states, two interleaved stamp sequences: a stamp going backwards, or
  the same stamp again with other values (the supervisor's stamp checks).

This module holds the first two; the supervisor (ptss_aftc.control.supervisor)
asks :meth:`InputConflict.active` each tick and holds 0 V or trips by the mode.
"""
from __future__ import annotations

from typing import Sequence

TOPICS: tuple[str, ...] = ('joint_states', 'command', 'reference')
"""The supervisor's names of the guarded inputs (els/joint_states, actuator/command,
load/torque_reference)."""

MODES: tuple[str, ...] = ('trip', 'hold')
MODE_DESCRIPTION = (
    'what the loop does while an input topic (els/joint_states, actuator/command, '
    'load/torque_reference) has more than one publisher: trip = latch the trip '
    'input_conflict (0 V until ~/reset, refused while the conflict persists); hold = 0 V '
    'while it lasts, then resume from rest (law reset) once one publisher is left. '
    'Either way no message of either publisher reaches the law meanwhile. trip is the '
    'default: two rigs on one domain is a set-up error the operator must see and clear, '
    'and a loop that resumes by itself would restart a test nobody is watching')


class InputConflict:
    """What is known of extra publishers on each of :data:`TOPICS`.

    ``matched[topic]``: the largest publisher count an arrival saw since the last graph
    check that found one publisher (0: none above one); ``listed[topic]``: the
    publishers the last graph check listed
    (names with gids); ``topic_names[topic]``: the resolved topic name, for messages.
    :attr:`active`: whether any input has more than one publisher now (kept up to
    date, read each tick); ``episodes`` counts the times a conflict began.
    """

    def __init__(self) -> None:
        self.matched: dict[str, int] = dict.fromkeys(TOPICS, 0)
        self.listed: dict[str, tuple[str, ...]] = {t: () for t in TOPICS}
        self.topic_names: dict[str, str] = {'joint_states': 'els/joint_states',
                                            'command': 'actuator/command',
                                            'reference': 'load/torque_reference'}
        self.episodes = 0
        self.active = False

    def arrival(self, topic: str, publishers: int) -> bool:
        """A message on ``topic`` arrived while ``publishers`` were matched: whether it
        may be used (no input has more than one publisher).

        A count back at one does not end a conflict: the messages the other writer sent
        before it left may still be queued, and reach the callback with that count.
        Only the graph check ends it (:meth:`graph`), a timer event that comes after
        the messages queued before it."""
        if publishers > self.matched[topic] and publishers > 1:  # one: a compare or two
            self.matched[topic] = publishers
            self._note()
        return not self.active

    def graph(self, topic: str, resolved: str, publishers: Sequence[str],
              count: int = 0) -> None:
        """The graph check's ``publishers`` of ``topic`` (resolved name ``resolved``;
        the node names them when the graph or its subscription counts ``count`` > 1);
        one or none ends what the arrivals showed (the extra writer left)."""
        self.topic_names[topic] = resolved
        self.listed[topic] = tuple(publishers)
        if max(len(publishers), count) <= 1:
            self.matched[topic] = 0
        self._note()

    def topics(self) -> list[str]:
        """The topics with more than one publisher now."""
        return [t for t in TOPICS if self.matched[t] > 1 or len(self.listed[t]) > 1]

    def describe(self) -> str:
        """The conflict in words, naming the publishers where the graph listed them."""
        parts = []
        for t in self.topics():
            names = self.listed[t]
            n = max(self.matched[t], len(names))
            who = ', '.join(names) if len(names) > 1 else 'not yet named by the graph'
            parts.append(f'{n} publishers on {self.topic_names[t]}: {who}')
        return ('; '.join(parts) + '; another rig or tool on this ROS domain? stop it '
                '(or move it to another domain or namespace)') if parts else 'none'

    def _note(self) -> None:
        now = bool(self.topics())
        if now and not self.active:
            self.episodes += 1
        self.active = now
