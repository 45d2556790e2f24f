"""The actor and critic networks, as rsl-rl model configs, and the project's own temporal CNN model.

`--arch` picks one of four families (Table III of the paper):
    lstm, gru  rsl-rl `RNNModel` (one recurrent layer feeding an MLP head)
    mlp        rsl-rl `MLPModel` (the paper's "Original")
    cnn1d      `CNN1DModel` below: a 1-D convolution over time across the stacked frame history
The critic uses the actor's temporal module (LSTM, GRU or convolution) unless `critic_temporal` is off, which
gives it a plain MLP: a critic that sees privileged state needs little memory, and an LSTM critic doubles the
update cost.
A cnn1d critic keeps as many convolutions as its (shorter) frame history allows.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any, ClassVar

import torch
from rsl_rl.models import MLPModel
from rsl_rl.modules import HiddenState
from rsl_rl.utils import resolve_nn_activation
from tensordict import TensorDict
from torch import nn

from hiwalk.train.config import ARCHS, ConfigError

CNN1D_CLASS = "hiwalk.train.models:CNN1DModel"


class ModelSetupError(ConfigError):
    """An architecture that cannot be built for the observation layout: a setting error, named in the message."""


class CNN1DModel(MLPModel):
    """Temporal 1-D convolution over a flat frame history (oldest frame first), then an MLP head.

    The observation group is the frame stack flattened to `frames * frame_dim` values; the model views it as
    `frame_dim` channels over `frames` time steps, so the kernel slides along time (Table II: filter size 3).
    Valid convolutions, no padding: every output step sees only real frames.
    """

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        frames: int,
        hidden_dims: Sequence[int] = (256, 128),
        activation: str = "elu",
        obs_normalization: bool = False,
        distribution_cfg: dict | None = None,
        conv_channels: Sequence[int] = (32, 32),
        kernel_size: int = 3,
    ) -> None:
        self.frames = frames
        self.conv_channels = tuple(conv_channels)
        self.kernel_size = kernel_size
        # The parent sizes its MLP head from `_get_latent_dim`, which needs the conv geometry above.
        super().__init__(obs, obs_groups, obs_set, output_dim, tuple(hidden_dims), activation,
                         obs_normalization, distribution_cfg)
        self.conv = TemporalConv(frames, self.frame_dim, self.conv_channels, kernel_size, activation)

    @property
    def frame_dim(self) -> int:
        return self.obs_dim // self.frames

    def get_latent(
        self, obs: TensorDict, masks: torch.Tensor | None = None, hidden_state: HiddenState = None
    ) -> torch.Tensor:
        return self.conv(super().get_latent(obs))

    def as_jit(self) -> nn.Module:
        return _ExportedCNN1D(self)

    def as_onnx(self) -> nn.Module:
        return _OnnxCNN1D(self)

    def _get_latent_dim(self) -> int:
        if self.frames < 1 or self.obs_dim % self.frames:
            raise ModelSetupError(f"cnn1d: observation size {self.obs_dim} is not a whole number of "
                                  f"{self.frames} frames")
        shrink = len(self.conv_channels) * (self.kernel_size - 1)
        steps = self.frames - shrink
        if steps < 1:
            raise ModelSetupError(f"cnn1d: {len(self.conv_channels)} convolutions of kernel "
                                  f"{self.kernel_size} need at least {shrink + 1} frames, the layout gives "
                                  f"{self.frames}")
        return self.conv_channels[-1] * steps


class TemporalConv(nn.Module):
    """Valid 1-D convolutions along time: (..., frames * frame_dim) flat history -> (..., latent)."""

    def __init__(self, frames: int, frame_dim: int, channels: tuple[int, ...], kernel_size: int,
                 activation: str) -> None:
        super().__init__()
        self.frames = frames
        layers: list[nn.Module] = []
        for in_channels, out_channels in zip((frame_dim, *channels[:-1]), channels, strict=True):
            layers += [nn.Conv1d(in_channels, out_channels, kernel_size), resolve_nn_activation(activation)]
        self.layers = nn.Sequential(*layers, nn.Flatten())

    def forward(self, flat: torch.Tensor) -> torch.Tensor:
        # Conv1d wants (batch, channels, time): frames become time, a frame's values the channels.
        series = flat.reshape(-1, self.frames, flat.shape[-1] // self.frames).transpose(1, 2)
        shape: list[int] = list(flat.shape[:-1])
        shape.append(-1)
        return self.layers(series).reshape(shape)


class _ExportedCNN1D(nn.Module):
    """The deterministic CNN1D actor on one flat observation, for TorchScript."""

    def __init__(self, model: CNN1DModel) -> None:
        super().__init__()
        self.input_size = model.obs_dim
        self.obs_normalizer = copy.deepcopy(model.obs_normalizer)
        self.conv = copy.deepcopy(model.conv)
        self.mlp = copy.deepcopy(model.mlp)
        self.deterministic_output = (model.distribution.as_deterministic_output_module()
                                     if model.distribution is not None else nn.Identity())

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.deterministic_output(self.mlp(self.conv(self.obs_normalizer(obs))))

    @torch.jit.export
    def reset(self) -> None:
        """Stateless: nothing to reset (the interface rsl-rl's exporters expect)."""


class _OnnxCNN1D(_ExportedCNN1D):
    """The same network with the names and dummy inputs rsl-rl's ONNX export reads."""

    is_recurrent = False
    input_names: ClassVar[list[str]] = ["obs"]
    output_names: ClassVar[list[str]] = ["actions"]

    def get_dummy_inputs(self) -> tuple[torch.Tensor]:
        return (torch.zeros(1, self.input_size),)


def model_cfgs(
    arch: str,
    *,
    actor_frames: int,
    critic_frames: int,
    rnn_hidden_dim: int = 128,
    actor_hidden_dims: Sequence[int] = (256, 128),
    critic_hidden_dims: Sequence[int] = (256, 256, 128),
    critic_temporal: bool = True,
    conv_channels: Sequence[int] = (32, 32),
    kernel_size: int = 3,
    activation: str = "elu",
    init_noise_std: float = 1.0,
    obs_normalization: bool = True,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The rsl-rl 5.5 `actor` and `critic` config dicts for one architecture family."""
    if arch not in ARCHS:
        raise ModelSetupError(f"model.arch: expected one of {', '.join(ARCHS)}, got {arch!r}")
    common = {"activation": activation, "obs_normalization": obs_normalization}
    distribution = {"class_name": "GaussianDistribution", "init_std": init_noise_std, "std_type": "scalar",
                    "learn_std": True}

    def temporal(frames: int, hidden_dims: Sequence[int]) -> dict[str, Any]:
        if arch in ("lstm", "gru"):
            return {"class_name": "RNNModel", "rnn_type": arch, "rnn_hidden_dim": rnn_hidden_dim,
                    "rnn_num_layers": 1, "hidden_dims": list(hidden_dims), **common}
        if arch == "cnn1d":
            layers = min(len(conv_channels), (frames - 1) // (kernel_size - 1))
            if layers >= 1:
                return {"class_name": CNN1D_CLASS, "frames": frames, "kernel_size": kernel_size,
                        "conv_channels": list(conv_channels[:layers]), "hidden_dims": list(hidden_dims),
                        **common}
        return plain(hidden_dims)

    def plain(hidden_dims: Sequence[int]) -> dict[str, Any]:
        return {"class_name": "MLPModel", "hidden_dims": list(hidden_dims), **common}

    if arch == "cnn1d" and kernel_size < 2:
        raise ModelSetupError(f"model.kernel_size: a temporal convolution needs a kernel >= 2, "
                              f"got {kernel_size}")
    if arch == "cnn1d" and actor_frames < kernel_size:
        raise ModelSetupError(f"model.arch: cnn1d convolves over the frame history, but the observation "
                              f"layout gives the actor {actor_frames} frame(s), fewer than the kernel size "
                              f"{kernel_size} (use observation.layout=paper)")
    actor = {**temporal(actor_frames, actor_hidden_dims), "distribution_cfg": distribution}
    critic = temporal(critic_frames, critic_hidden_dims) if critic_temporal else plain(critic_hidden_dims)
    return actor, critic
