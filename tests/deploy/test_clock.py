"""The clocks: lockstep advances the mock exactly one period per cycle; real time keeps its phase and
reports a cycle that overran as a missed deadline."""

from __future__ import annotations

import time

import pytest

from hiwalk.deploy.clock import LockstepClock, RealTimeClock


class FakeSimulator:
    physics_dt = 0.001

    def __init__(self) -> None:
        self.sim_time = 0.0
        self.advances: list[float] = []

    def advance(self, seconds: float) -> None:
        self.advances.append(seconds)
        self.sim_time += seconds


@pytest.mark.parametrize("make", [lambda sim: LockstepClock(sim, 0.02),
                                  lambda sim: RealTimeClock(0.02, simulator=sim)])
def test_with_a_simulator_each_cycle_is_one_physics_step_then_the_rest_of_the_period(make):
    sim = FakeSimulator()
    clock = make(sim)
    clock.start()
    starts = []
    for _ in range(4):
        clock.wait_next_tick()
        starts.append(clock.now())
        clock.wait_for_replies()  # the replies come one physics step after the command
        assert clock.now() == pytest.approx(starts[-1] + sim.physics_dt)
        assert clock.reply_timeout_s == 0.0
    assert starts == pytest.approx([0.0, 0.02, 0.04, 0.06])
    clock.bus_wait(0.1)  # what the bus's probe uses: one physics step per wait
    assert sim.advances[-1] == sim.physics_dt


def test_real_time_ticks_keep_their_phase_and_skip_what_an_overrun_swallowed():
    clock = RealTimeClock(0.02)
    assert clock.bus_wait is None and clock.reply_timeout_s > 0
    clock.start()
    first = clock.wait_next_tick()
    second = clock.wait_next_tick()
    assert not first.missed and not second.missed
    assert second.scheduled - first.scheduled == pytest.approx(0.02)
    time.sleep(0.05)  # a cycle that took 2.5 periods
    late = clock.wait_next_tick()
    assert late.missed and late.index == 2 and late.lateness > 0.025
    after = clock.wait_next_tick()
    assert after.index == 4  # period 3 was swallowed; period 4 starts on the original phase
    assert after.scheduled == pytest.approx(first.scheduled + 4 * 0.02)


class SlowSimulator(FakeSimulator):
    """Takes `wall_per_sim` wall seconds per simulated second: slower than real time when above 1."""

    def __init__(self, wall_per_sim: float) -> None:
        super().__init__()
        self.wall_per_sim = wall_per_sim

    def advance(self, seconds: float) -> None:
        super().advance(seconds)
        time.sleep(seconds * self.wall_per_sim)


def test_a_mock_slower_than_real_time_pushes_the_schedule_back_instead_of_missing_deadlines():
    sim = SlowSimulator(wall_per_sim=1.5)
    clock = RealTimeClock(0.02, simulator=sim)
    clock.start()
    ticks = []
    for _ in range(5):
        ticks.append(clock.wait_next_tick())
        clock.wait_for_replies()
    assert not any(t.missed for t in ticks)
    assert [t.index for t in ticks] == [0, 1, 2, 3, 4]  # no period skipped: simulated time stays whole
    assert max(t.lateness for t in ticks) < 0.005
    assert clock.stretched_s == pytest.approx(4 * 0.5 * 0.02, abs=0.015)  # each period ran half a period over


def test_with_a_slow_mock_the_loop_still_misses_a_deadline_it_overran_itself():
    sim = SlowSimulator(wall_per_sim=1.2)
    clock = RealTimeClock(0.02, simulator=sim)
    clock.start()
    clock.wait_next_tick()
    clock.wait_for_replies()
    time.sleep(0.04)  # the loop's own work: two periods, whatever the simulator took
    late = clock.wait_next_tick()
    assert late.missed
    assert 0.015 < late.lateness < 0.035  # the loop's own 20 ms overrun; the simulator's time is not counted
