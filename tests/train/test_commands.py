"""Velocity commands: drawn per environment within their ranges, a share of standing, redrawn on an interval."""

from __future__ import annotations

import torch

from hiwalk.train.commands import CommandSampler
from hiwalk.train.config import CommandConfig


def sampler(n: int, **cfg: object) -> CommandSampler:
    return CommandSampler(CommandConfig(**cfg), n, "cpu", 0.02, torch.Generator().manual_seed(0))


def test_draws_cover_the_ranges_with_a_share_of_standing() -> None:
    commands = sampler(20000, standing_fraction=0.25)
    commands.resample(torch.arange(20000))
    moving = commands.command[~commands.standing]
    for axis, (low, high) in enumerate(((-0.4, 0.8), (-0.3, 0.3), (-0.8, 0.8))):   # the defaults
        assert moving[:, axis].min() >= low and moving[:, axis].max() <= high
        assert moving[:, axis].min() < low + 0.01 and moving[:, axis].max() > high - 0.01
    assert abs(commands.standing.float().mean().item() - 0.25) < 0.02
    assert torch.all(commands.command[commands.standing] == 0)


def test_a_share_of_the_moving_commands_has_one_axis_only() -> None:
    commands = sampler(30000, standing_fraction=0.0, single_axis_fraction=0.3, standing_deadband=(0, 0, 0))
    commands.resample(torch.arange(30000))
    nonzero = (commands.command != 0).sum(dim=1)
    assert abs((nonzero == 1).float().mean().item() - 0.3) < 0.02
    assert torch.all((nonzero == 1) | (nonzero == 3))
    single = commands.command[nonzero == 1]
    for axis, (low, high) in enumerate(((-0.4, 0.8), (-0.3, 0.3), (-0.8, 0.8))):   # each alone, its whole range
        alone = single[single[:, axis] != 0, axis]
        assert abs(alone.numel() / single.shape[0] - 1 / 3) < 0.03
        assert low <= alone.min() < low + 0.02 and high - 0.02 < alone.max() <= high
    none = sampler(1000, single_axis_fraction=0.0, standing_fraction=0.0, standing_deadband=(0, 0, 0))
    none.resample(torch.arange(1000))
    assert torch.all((none.command != 0).sum(dim=1) == 3)


RANGES = ((-0.4, 0.8), (-0.3, 0.3), (-0.8, 0.8))   # the defaults
DEADBAND = (0.1, 0.1, 0.2)


def test_an_axis_within_the_deadband_is_zero_and_a_command_with_none_left_stands() -> None:
    commands = sampler(60000, standing_fraction=0.0, single_axis_fraction=0.0, standing_deadband=DEADBAND)
    commands.resample(torch.arange(60000))
    command = commands.command
    zero_share = [2 * band / (high - low) for band, (low, high) in zip(DEADBAND, RANGES, strict=True)]
    for axis, band in enumerate(DEADBAND):
        values = command[:, axis]
        assert torch.all((values == 0) | (values.abs() >= band))
        assert abs((values == 0).float().mean().item() - zero_share[axis]) < 0.01
    assert torch.equal(commands.standing, (command == 0).all(dim=1))
    expected = zero_share[0] * zero_share[1] * zero_share[2]   # 1.4 %: every axis small at once
    assert abs(commands.standing.float().mean().item() - expected) < 0.003


def test_a_single_axis_command_is_drawn_from_outside_the_deadband() -> None:
    commands = sampler(30000, standing_fraction=0.0, single_axis_fraction=1.0, standing_deadband=DEADBAND)
    commands.resample(torch.arange(30000))
    assert not commands.standing.any()
    for axis, (band, (low, high)) in enumerate(zip(DEADBAND, RANGES, strict=True)):
        alone = commands.command[commands.command[:, axis] != 0, axis]
        assert torch.all(alone.abs() >= band)
        assert low <= alone.min() < low + 0.02 and high - 0.02 < alone.max() <= high
        assert -band - 0.02 < alone[alone < 0].max() and alone[alone > 0].min() < band + 0.02
        # uniform over what is left of the range: each side in proportion to its length
        below, above = -band - low, high - band
        assert abs((alone < 0).float().mean().item() - below / (below + above)) < 0.03


def test_a_fixed_command_is_kept_and_a_fixed_small_one_stands() -> None:
    fixed = sampler(100, lin_vel_x=(0.4, 0.4), lin_vel_y=(0.0, 0.0), ang_vel_z=(0.05, 0.05),
                    standing_fraction=0.0, single_axis_fraction=0.5, standing_deadband=DEADBAND)
    fixed.resample(torch.arange(100))
    vx = fixed.command[:, 0]
    assert torch.all(fixed.command[:, 1:] == 0) and torch.all((vx == 0) | torch.isclose(vx, torch.tensor(0.4)))
    # the draws whose one axis was the turn (0.05, within the deadband) are standing
    assert torch.equal(fixed.standing, vx == 0) and 0 < fixed.standing.sum() < 100


def test_commands_hold_until_their_interval_then_change() -> None:
    commands = sampler(8, resample_interval_s=0.1)   # 5 policy steps
    commands.resample(torch.arange(8))
    first = commands.command.clone()
    for _ in range(4):
        commands.step()
        assert torch.equal(commands.command, first)
    commands.step()
    assert torch.all(torch.any(commands.command != first, dim=1) | commands.standing)


def test_resampling_some_envs_leaves_the_others() -> None:
    commands = sampler(4, standing_fraction=0.0, single_axis_fraction=0.0, standing_deadband=(0, 0, 0))
    commands.resample(torch.arange(4))
    before = commands.command.clone()
    commands.resample(torch.tensor([1, 3]))
    assert torch.equal(commands.command[[0, 2]], before[[0, 2]])
    assert torch.all(commands.command[[1, 3]] != before[[1, 3]])


def at_edge(command: torch.Tensor) -> torch.Tensor:
    """(n, 3) whether each axis sits on its range's low or high edge."""
    low = torch.tensor([r[0] for r in RANGES])
    high = torch.tensor([r[1] for r in RANGES])
    return torch.isclose(command, low) | torch.isclose(command, high)


def test_a_share_of_the_moving_commands_has_one_axis_at_its_edge_on_its_own_side() -> None:
    plain = sampler(20000, standing_fraction=0.0, edge_fraction=0.0, standing_deadband=DEADBAND)
    pushed = sampler(20000, standing_fraction=0.0, edge_fraction=0.3, standing_deadband=DEADBAND)
    for commands in (plain, pushed):
        commands.resample(torch.arange(20000))
    assert not at_edge(plain.command).any()
    edges = at_edge(pushed.command)
    moving = ~pushed.standing
    assert torch.all(edges.sum(dim=1) <= 1)
    assert abs(edges.any(dim=1)[moving].float().mean().item() - 0.3) < 0.02
    # the same draws, one axis moved outward: its sign kept, the other axes as they were
    changed = pushed.command != plain.command
    assert torch.equal(changed, edges)
    assert torch.all(torch.sign(pushed.command[changed]) == torch.sign(plain.command[changed]))
    assert torch.all(pushed.command[changed].abs() >= plain.command[changed].abs())
    # every axis has its turn, also beside another moving axis (the top speed while turning)
    both = (pushed.command != 0).sum(dim=1) >= 2
    for axis in range(3):
        assert (edges[:, axis] & both).float().mean().item() > 0.03


def test_with_every_command_pushed_each_moving_one_has_an_axis_at_its_edge() -> None:
    commands = sampler(5000, standing_fraction=0.2, edge_fraction=1.0, standing_deadband=DEADBAND)
    commands.resample(torch.arange(5000))
    moving = ~commands.standing
    assert torch.all(at_edge(commands.command).any(dim=1) == moving)
