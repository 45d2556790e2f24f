"""RewardsConfig, the validated reward settings: a weight per term of the reward table (reward_table.py), the
paper's coordination form and ablation, and every term parameter (reward_parameters.py).

Weights follow the mjlab convention: a term returns an unweighted measure and its weight carries the sign,
so the paper's penalties `R = -lambda * |...|` appear here as negative weights `-lambda`. A term whose weight
is 0, or that is missing from `weights`, is not computed. docs/rewards.md explains every value. This module
loads without torch (the training config imports it); the table, whose rows hold the term functions, is read
once a config is made.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import AfterValidator, Field, ValidationInfo, field_validator
from pydantic.dataclasses import dataclass

from hiwalk.train.reward_parameters import COORDINATION_FORMS, RewardParameters
from hiwalk.train.sections import ConfigError, Flag, Number, section


class RewardsConfigError(ConfigError):
    """A reward setting that cannot be used; the message is one line naming the field."""


def _default_weights() -> dict[str, float]:
    from hiwalk.train.reward_table import REWARD_TABLE  # torch where installed: only once a config is made

    return {term.name: term.weight for term in REWARD_TABLE}


def _known_term(name: str) -> str:
    from hiwalk.train.reward_table import TERM_NAMES

    if name not in TERM_NAMES:
        raise ValueError(f"unknown reward term (expected one of {', '.join(TERM_NAMES)})")
    return name


@dataclass
class _Settings:
    weights: dict[Annotated[str, AfterValidator(_known_term)], Number] = Field(
        default_factory=_default_weights, description="term -> weight; a term at 0 or missing is not computed")
    coordination_form: Literal[COORDINATION_FORMS] = Field(  # type: ignore[valid-type]
        "intent", description="Eq. 1-9: intent (the equations' stated aim) or literal (as printed)")
    arm_and_coordination: Flag = Field(True, description="false zeroes every Eq. 1-9 term (the ablation)")
    only_positive_rewards: Flag = Field(True, description="Humanoid-Gym clips each step's total at 0")


@section("rewards", RewardsConfigError)
class RewardsConfig(RewardParameters, _Settings):  # fields in that order: the settings, then the parameters

    @field_validator("feet_max_distance", "knee_max_distance", "arm_speed_max")
    @classmethod
    def _above_its_minimum(cls, value: float, info: ValidationInfo) -> float:
        low = info.field_name.replace("_max", "_min")  # type: ignore[union-attr]
        if low in info.data and info.data[low] >= value:
            raise ValueError(f"expected more than {low} ({info.data[low]}), got {value}")
        return value

    def active_weights(self) -> dict[str, float]:
        """The non-zero weights in table order, with Eq. 1-9 removed when arm_and_coordination is off."""
        from hiwalk.train.reward_table import REWARD_TABLE

        return {term.name: float(self.weights[term.name]) for term in REWARD_TABLE
                if self.weights.get(term.name, 0.0) != 0.0 and (self.arm_and_coordination or not term.paper)}
