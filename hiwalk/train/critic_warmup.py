"""PPO that trains the critic alone for its first updates: the warm-up of a run whose actor was loaded from a
policy file (hiwalk.train.init_policy) while its critic starts from random weights.

A random critic's values make the first advantages noise; PPO steps on noise would walk a trained actor away
from what it knew before the critic could say anything useful. During the warm-up the actor's parameters (its
network and action noise) take no gradient and its observation normaliser does not update, so the actor that
collects the rollouts is exactly the file's; the learning rate the adaptive schedule would move on the actor's
(zero) KL is put back after each warm-up update.
"""

from __future__ import annotations

from typing import Any

from rsl_rl.algorithms import PPO

CRITIC_WARMUP_PPO_CLASS = "hiwalk.train.critic_warmup:CriticWarmupPPO"


class CriticWarmupPPO(PPO):
    """rsl-rl's PPO whose first `critic_warmup_updates` updates leave the actor untouched."""

    def __init__(self, *args: Any, critic_warmup_updates: int = 0, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.critic_warmup_updates = critic_warmup_updates

    def update(self) -> dict[str, float]:
        if self.critic_warmup_updates <= 0:
            return super().update()
        actor = self.get_policy()
        parameters = [p for p in actor.parameters() if p.requires_grad]
        normaliser = getattr(actor, "obs_normalizer", None)
        until = getattr(normaliser, "until", None)
        learning_rate = self.learning_rate
        try:
            for parameter in parameters:
                parameter.requires_grad_(False)
            if normaliser is not None and hasattr(normaliser, "count"):
                normaliser.until = int(normaliser.count)  # rsl-rl's normaliser stops learning at `until`
            return super().update()
        finally:
            for parameter in parameters:
                parameter.requires_grad_(True)
            if normaliser is not None and hasattr(normaliser, "count"):
                normaliser.until = until
            self.learning_rate = learning_rate
            for group in self.optimizer.param_groups:
                group["lr"] = learning_rate
            self.critic_warmup_updates -= 1
