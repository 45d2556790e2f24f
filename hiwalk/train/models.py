"""The actor and critic networks, as rsl-rl model configs, and the project's own temporal CNN model.

`--arch` picks one of four families (Table III of the paper):
    lstm, gru  rsl-rl `RNNModel` (one recurrent layer feeding an MLP head), or with `model.mirror`
               `MirroredRNNModel` below: the same network, left-right symmetric by construction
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
from rsl_rl.models import MLPModel, RNNModel
from rsl_rl.modules import HiddenState
from rsl_rl.utils import resolve_nn_activation
from tensordict import TensorDict
from torch import nn

from hiwalk.mirror import Mirror, MirrorError, actor_mirror, joint_mirror
from hiwalk.robot import Robot
from hiwalk.train.config import ConfigError, TrainConfig
from hiwalk.train.names import ARCHS

CNN1D_CLASS = "hiwalk.train.models:CNN1DModel"
MIRRORED_RNN_CLASS = "hiwalk.train.models:MirroredRNNModel"
RECURRENT_CLASSES = ("RNNModel", MIRRORED_RNN_CLASS)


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


class MirroredRNNModel(RNNModel):
    """An `RNNModel` whose deterministic output is left-right symmetric by construction.

    mean(o) = 1/2 (f(o) + M_a f(M_o o)): the recurrent network f runs on the observation and on its mirror
    image M_o o (`hiwalk.mirror`), each stream with its own recurrent state, and the mirror image's output is
    mirrored back by M_a before the two are averaged. Whatever f learns, the robot that sees the mirrored
    world does the mirrored thing, so a gait cannot favour one side. The two streams share every weight
    and the observation normaliser, so the state dict is an `RNNModel`'s and one loads into the other.

    The two states travel side by side, (layers, N, 2 * hidden), so that rsl-rl's rollout storage, resets and
    recurrent mini-batches treat them as one state per robot; inside, the streams run as one batch of 2N.
    """

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        obs_mirror_index: Sequence[int],
        obs_mirror_sign: Sequence[float],
        action_mirror_index: Sequence[int],
        action_mirror_sign: Sequence[float],
        **rnn_kwargs: Any,
    ) -> None:
        super().__init__(obs, obs_groups, obs_set, output_dim, **rnn_kwargs)
        if len(obs_mirror_index) != self.obs_dim or len(action_mirror_index) != output_dim:
            raise ModelSetupError(f"model.mirror: a mirror of {len(obs_mirror_index)} observation and "
                                  f"{len(action_mirror_index)} action values, the model has {self.obs_dim} "
                                  f"and {output_dim}")
        if self.distribution is not None and self.distribution.input_dim != output_dim:
            raise ModelSetupError("model.mirror: the output distribution must take the action mean alone")
        # Not persistent: they follow from the robot description, and the state dict stays an RNNModel's.
        self.register_buffer("obs_mirror_index", torch.as_tensor(obs_mirror_index), persistent=False)
        self.register_buffer("obs_mirror_sign", torch.as_tensor(obs_mirror_sign), persistent=False)
        self.register_buffer("action_mirror_index", torch.as_tensor(action_mirror_index), persistent=False)
        self.register_buffer("action_mirror_sign", torch.as_tensor(action_mirror_sign), persistent=False)

    def forward(
        self,
        obs: TensorDict,
        masks: torch.Tensor | None = None,
        hidden_state: HiddenState = None,
        stochastic_output: bool = False,
    ) -> torch.Tensor:
        mlp_output = self._average(self.mlp(self.get_latent(obs, masks, hidden_state)))
        if self.distribution is None:
            return mlp_output
        if stochastic_output:
            self.distribution.update(mlp_output)
            return self.distribution.sample()
        return self.distribution.deterministic_output(mlp_output)

    def get_latent(
        self, obs: TensorDict, masks: torch.Tensor | None = None, hidden_state: HiddenState = None
    ) -> torch.Tensor:
        """Both streams' recurrent outputs, (..., 2N, hidden): the observation's first, its mirror's after."""
        raw = torch.cat([obs[group] for group in self.obs_groups], dim=-1)
        both = self.obs_normalizer(torch.cat([raw, self._mirror_obs(raw)], dim=-2))
        if masks is not None:
            masks = torch.cat([masks, masks], dim=-1)
            hidden_state = _unpacked(hidden_state)
        return self.rnn(both, masks, hidden_state).squeeze(0)

    def reset(self, dones: torch.Tensor | None = None, hidden_state: HiddenState = None) -> None:
        if dones is None:
            self.rnn.reset(None, _unpacked(hidden_state))
        else:
            self.rnn.reset(torch.cat([dones, dones]))

    def get_hidden_state(self) -> HiddenState:
        return _packed(self.rnn.hidden_state)  # type: ignore[arg-type]

    def detach_hidden_state(self, dones: torch.Tensor | None = None) -> None:
        self.rnn.detach_hidden_state(None if dones is None else torch.cat([dones, dones]))

    def as_jit(self) -> nn.Module:
        # RNNModel's TorchScript copy would drop the mirror and export a different policy without a word.
        raise NotImplementedError("a mirrored actor exports to ONNX (hiwalk-export), not to TorchScript")

    def as_onnx(self) -> nn.Module:
        return _OnnxMirroredRNN(self)

    def _mirror_obs(self, raw: torch.Tensor) -> torch.Tensor:
        return raw[..., self.obs_mirror_index] * self.obs_mirror_sign

    def _average(self, both: torch.Tensor) -> torch.Tensor:
        original, mirrored = both.chunk(2, dim=-2)
        return 0.5 * (original + mirrored[..., self.action_mirror_index] * self.action_mirror_sign)


def _unpacked(state: HiddenState) -> HiddenState:
    """(layers, N, 2 * hidden) side by side -> (layers, 2N, hidden), the observation's stream first."""
    return _regrouped(state, split=-1, join=-2)


def _packed(state: HiddenState) -> HiddenState:
    """Inverse of `_unpacked`."""
    return _regrouped(state, split=-2, join=-1)


def _regrouped(state: HiddenState, split: int, join: int) -> HiddenState:
    """Each tensor of `state` cut in two along `split` (the two streams) and the halves joined along `join`."""
    if state is None:
        return None
    if isinstance(state, tuple):
        return tuple(_regrouped(part, split, join) for part in state)  # type: ignore[return-value]
    return torch.cat(state.chunk(2, dim=split), dim=join)


class _OnnxMirroredRNN(nn.Module):
    """The deterministic mirrored actor on explicit packed states: obs, h_in[, c_in] -> actions, h_out[, c_out].

    Reshapes rather than slices by the batch size, so the exported graph keeps a dynamic batch axis.
    """

    is_recurrent = True

    def __init__(self, model: MirroredRNNModel) -> None:
        super().__init__()
        self.obs_normalizer = copy.deepcopy(model.obs_normalizer)
        self.rnn = copy.deepcopy(model.rnn.rnn)
        self.mlp = copy.deepcopy(model.mlp)
        self.deterministic_output = (model.distribution.as_deterministic_output_module()
                                     if model.distribution is not None else nn.Identity())
        for name in ("obs_mirror_index", "obs_mirror_sign", "action_mirror_index", "action_mirror_sign"):
            self.register_buffer(name, getattr(model, name).detach().clone().cpu())
        self.is_lstm = isinstance(self.rnn, nn.LSTM)
        self.input_size = model.obs_dim
        self.hidden_size = self.rnn.hidden_size
        self.num_layers = self.rnn.num_layers

    def forward(self, obs: torch.Tensor, h_in: torch.Tensor,
                c_in: torch.Tensor | None = None) -> tuple[torch.Tensor, ...]:
        mirrored = obs[:, self.obs_mirror_index] * self.obs_mirror_sign
        both = self.obs_normalizer(torch.stack([obs, mirrored]).reshape(-1, self.input_size))
        if self.is_lstm:
            latent, (h_out, c_out) = self.rnn(both.unsqueeze(0), (self._split(h_in), self._split(c_in)))
            states: tuple[torch.Tensor, ...] = (self._join(h_out), self._join(c_out))
        else:
            latent, h_out = self.rnn(both.unsqueeze(0), self._split(h_in))
            states = (self._join(h_out),)
        out = self.deterministic_output(self.mlp(latent.squeeze(0))).reshape(2, -1, self.action_mirror_index.numel())
        actions = 0.5 * (out[0] + out[1][:, self.action_mirror_index] * self.action_mirror_sign)
        return (actions, *states)

    def _split(self, packed: torch.Tensor) -> torch.Tensor:
        """(layers, B, 2H) -> (layers, 2B, H), the observation's stream first."""
        halves = packed.reshape(self.num_layers, -1, 2, self.hidden_size).transpose(1, 2)
        return halves.reshape(self.num_layers, -1, self.hidden_size)

    def _join(self, state: torch.Tensor) -> torch.Tensor:
        halves = state.reshape(self.num_layers, 2, -1, self.hidden_size).transpose(1, 2)
        return halves.reshape(self.num_layers, -1, 2 * self.hidden_size)

    def get_dummy_inputs(self) -> tuple[torch.Tensor, ...]:
        state = torch.zeros(self.num_layers, 1, 2 * self.hidden_size)
        obs = torch.zeros(1, self.input_size)
        return (obs, state, state.clone()) if self.is_lstm else (obs, state)

    @property
    def input_names(self) -> list[str]:
        return ["obs", "h_in", "c_in"] if self.is_lstm else ["obs", "h_in"]

    @property
    def output_names(self) -> list[str]:
        return ["actions", "h_out", "c_out"] if self.is_lstm else ["actions", "h_out"]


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
    mirror: tuple[Mirror, Mirror] | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The rsl-rl 5.5 `actor` and `critic` config dicts for one architecture family.

    `mirror` (the observation's and the action's, `hiwalk.mirror`) makes an lstm or gru actor symmetric by
    construction; the paper's feed-forward baselines stay as the paper has them, and the critic, which only
    scores, stays as it is.
    """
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
    if mirror is not None and arch in ("lstm", "gru"):
        obs_mirror, action_mirror = mirror
        actor |= {"class_name": MIRRORED_RNN_CLASS, "obs_mirror_index": list(obs_mirror.index),
                  "obs_mirror_sign": list(obs_mirror.sign), "action_mirror_index": list(action_mirror.index),
                  "action_mirror_sign": list(action_mirror.sign)}
    critic = temporal(critic_frames, critic_hidden_dims) if critic_temporal else plain(critic_hidden_dims)
    return actor, critic


def configured_model_cfgs(cfg: TrainConfig, robot: Robot) -> tuple[dict[str, Any], dict[str, Any]]:
    """`model_cfgs` for a run's settings, the mirror taken from the robot description it trains."""
    model = cfg.model
    mirror = None
    if model.mirror:
        try:
            joints = joint_mirror(robot.policy_joints)
            mirror = (actor_mirror(cfg.observation, joints), joints)
        except MirrorError as exc:
            raise ModelSetupError(f"model.mirror: {exc}") from None
    return model_cfgs(
        model.arch, actor_frames=cfg.observation.actor_frames, critic_frames=cfg.observation.critic_frames,
        rnn_hidden_dim=model.rnn_hidden_dim, actor_hidden_dims=model.actor_hidden_dims,
        critic_hidden_dims=model.critic_hidden_dims, critic_temporal=model.critic_temporal,
        conv_channels=model.conv_channels, kernel_size=model.kernel_size, activation=model.activation,
        init_noise_std=model.init_noise_std, obs_normalization=model.obs_normalization, mirror=mirror)
