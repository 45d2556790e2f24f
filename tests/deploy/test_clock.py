"""The clocks: lockstep advances the mock exactly one period per cycle; real time keeps its phase and
reports a cycle that overran as a missed deadline."""

from __future__ import annotations

import pytest

from hiwalk.deploy.clock import LockstepClock, RealTimeClock, Wall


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


class FakeWall(Wall):
    """A wall clock that moves only when the clock under test sleeps or spins, or a test says time passed."""

    def __init__(self) -> None:
        self.t = 100.0

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += seconds

    def spin_until(self, deadline: float) -> None:
        self.t = max(self.t, deadline)


def test_real_time_ticks_keep_their_phase_and_skip_what_an_overrun_swallowed():
    wall = FakeWall()
    clock = RealTimeClock(0.02, wall=wall)
    assert clock.bus_wait is None and clock.reply_timeout_s > 0
    clock.start()
    first = clock.wait_next_tick()
    wall.t += 0.005  # the loop's own work
    second = clock.wait_next_tick()
    assert not first.missed and not second.missed
    assert second.scheduled - first.scheduled == pytest.approx(0.02)
    assert second.started == pytest.approx(second.scheduled)  # slept, then spun to the period's start
    wall.t += 0.05  # a cycle that took 2.5 periods
    late = clock.wait_next_tick()
    assert late.missed and late.index == 2 and late.lateness == pytest.approx(0.03)
    after = clock.wait_next_tick()
    assert after.index == 4  # period 3 was swallowed; period 4 starts on the original phase
    assert after.scheduled == pytest.approx(first.scheduled + 4 * 0.02)


def test_the_real_time_clock_runs_on_the_system_wall_clock():
    clock = RealTimeClock(0.01)
    clock.start()
    first = clock.wait_next_tick()
    second = clock.wait_next_tick()
    assert second.started >= first.scheduled + 0.01  # never early, however busy the machine is
    assert clock.now() >= second.started


class SlowSimulator(FakeSimulator):
    """Takes `wall_per_sim` wall seconds per simulated second: slower than real time when above 1."""

    def __init__(self, wall: FakeWall, wall_per_sim: float) -> None:
        super().__init__()
        self.wall, self.wall_per_sim = wall, wall_per_sim

    def advance(self, seconds: float) -> None:
        super().advance(seconds)
        self.wall.t += seconds * self.wall_per_sim


def test_a_mock_slower_than_real_time_pushes_the_schedule_back_instead_of_missing_deadlines():
    wall = FakeWall()
    sim = SlowSimulator(wall, wall_per_sim=1.5)
    clock = RealTimeClock(0.02, simulator=sim, wall=wall)
    clock.start()
    ticks = []
    for _ in range(5):
        ticks.append(clock.wait_next_tick())
        clock.wait_for_replies()
    assert not any(t.missed for t in ticks)
    assert [t.index for t in ticks] == [0, 1, 2, 3, 4]  # no period skipped: simulated time stays whole
    assert max(t.lateness for t in ticks) == pytest.approx(0.0, abs=1e-9)
    assert clock.stretched_s == pytest.approx(4 * 0.5 * 0.02)  # each period ran half a period over


def test_with_a_slow_mock_the_loop_still_misses_a_deadline_it_overran_itself():
    wall = FakeWall()
    sim = SlowSimulator(wall, wall_per_sim=1.2)
    clock = RealTimeClock(0.02, simulator=sim, wall=wall)
    clock.start()
    clock.wait_next_tick()
    clock.wait_for_replies()
    wall.t += 0.04  # the loop's own work: two periods, whatever the simulator took
    late = clock.wait_next_tick()
    assert late.missed
    assert late.lateness == pytest.approx(0.02)  # the loop's own 20 ms overrun; the simulator's time excused
