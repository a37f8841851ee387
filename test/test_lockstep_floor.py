"""The lockstep benchmark's floor (bench/lockstep_floor.py): three bare nodes that run
the lockstep graph's message cycle with no work of their own, on real DDS."""
import math

import pytest

from bench.lockstep_floor import PERIOD_NS, FloorGraph, floor_lockstep

pytestmark = pytest.mark.ros


def test_the_floor_graph_steps_its_simulated_clock_once_per_controller_tick():
    with FloorGraph() as graph:
        graph.start()
        graph.run(400)
        ticks, steps = graph.controller.ticks, graph.simulator.steps
        now = graph.controller.get_clock().now().nanoseconds
    assert ticks >= 400
    # Lockstep: the simulator steps only on a voltage and a command; the controller
    # ticks once per /clock step (the clock it ticks on is the simulator's).
    assert ticks - 2 <= steps <= ticks + 1
    assert now == (steps + 1) * PERIOD_NS
    assert graph.controller.last  # the inputs reached it, raw bytes


def test_the_floor_refuses_to_wait_forever_for_a_graph_that_does_not_cycle():
    with FloorGraph() as graph:
        graph.start()
        voltage = next(iter(graph.simulator.subscriptions))  # its first: els/motor_voltage
        graph.simulator.destroy_subscription(voltage)
        with pytest.raises(RuntimeError, match='stopped at tick'):
            graph.run(50, timeout=1.0)


def test_floor_lockstep_gives_wall_seconds_per_simulated_second():
    wall_per_sim = floor_lockstep(0.1)
    assert math.isfinite(wall_per_sim) and wall_per_sim > 0.0
