"""Why a sample's stamp is far from the controller's clock, in words, ROS-free.

A sample that is seconds late is a stall; one that is 1.8e9 s "old" (or as far ahead)
comes from another clock: a lockstep simulator stamps simulated time (from 0) and
publishes /clock, a real-time rig stamps wall time. The controller must then run on
the same clock as the rig (``use_sim_time``). :class:`ClockSource` holds what the
node knows of its clock and turns an offset that large into the likely cause and
the fix, for the ``sensor_timeout`` trip detail and the /diagnostics message.
"""
from __future__ import annotations

from dataclasses import dataclass

CLOCK_MISMATCH = 1e3
"""s: a sample this far from the node clock (either way) is stamped by another clock,
not delayed: no stall of a running rig lasts that long, and simulated time started at
0 is more than 1e9 s from wall time."""


@dataclass
class ClockSource:
    """The node's clock: on simulated time (``use_sim_time``), and the publishers of
    /clock the graph lists (-1: not counted yet)."""

    sim_time: bool = False
    clock_publishers: int = -1

    def hint(self, age: float) -> str:
        """The likely cause of a sample ``age`` s old by the node clock (negative:
        ahead of it), starting with '; ', or '' when |age| < CLOCK_MISMATCH."""
        if not abs(age) >= CLOCK_MISMATCH:  # NaN too
            return ''
        clocks = (f'/clock has {self.clock_publishers} publisher(s)'
                  if self.clock_publishers >= 0 else '/clock not counted yet')
        if not self.sim_time and age > 0.0:
            if self.clock_publishers > 0:
                return (f'; the stamps are simulated time: {clocks} and use_sim_time is '
                        'false: the simulator publishes /clock (lockstep); start the '
                        'controller with use_sim_time:=true')
            return (f'; the stamps are {age:.0f} s behind wall time, as simulated time '
                    f'would be, and use_sim_time is false ({clocks}): if the rig is a '
                    'lockstep simulator (it publishes /clock), start the controller with '
                    'use_sim_time:=true')
        if self.sim_time and age < 0.0:
            return (f'; the stamps are {-age:.0f} s ahead of /clock, as wall time would be, '
                    f'and use_sim_time is true ({clocks}): the rig runs on wall time; start '
                    'the controller with use_sim_time:=false (or the rig on /clock)')
        return (f'; the stamps and the node clock differ by {abs(age):.0f} s: the rig and '
                f'the controller are on different clocks (use_sim_time is '
                f'{str(self.sim_time).lower()}, {clocks})')
