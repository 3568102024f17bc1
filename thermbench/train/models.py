"""The paper's thermal-to-depth networks: T-RefNet, a light encoder, a recurrent block, a decoder.

``build_model(ModelConfig(...))`` makes every combination the paper evaluates:

- T-RefNet (``trn``): a small residual conv refiner of the min-max normalised raw frame,
  optionally ending in a differentiable histogram equalisation (``trn_bins``); its output
  in [0, 1] feeds the encoder and is the 8-bit image ORB-SLAM3 sees.
- Encoders with a width multiplier (reduced widths keep them fast on a CPU):
  ``efficientnet_b0`` (MBConv with squeeze-excitation, SiLU), ``mobilenet`` (MobileNetV2
  inverted residuals, ReLU6) and ``resnet8`` (a stem and three basic blocks).
- A recurrent block at the bottleneck: ``convgru``; ``reservoir``, a fixed random
  recurrent layer of leaky-integrate-and-fire neurons between a trainable latent
  projection and a trainable readout; or ``none`` (the noRB ablation). Its output is
  added to the bottleneck features.
- A decoder with skip connections (and the refined image as the last skip, for sharp
  edges) that outputs metric depth, ``min_depth + (max_depth - min_depth) * sigmoid``.

The recurrent state is explicit: ``forward(thermal, *states)`` returns
``(depth, refined, *new_states)`` (``refined`` only with ``trn``), so that an ONNX export
has one ``state_in_*``/``state_out_*`` pair per state tensor (docs/model-contract.md).

Deliberately not here: pretrained weights (nothing can be downloaded here), torchvision.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn
from torch.nn import functional as F  # noqa: N812

from thermbench.train.config import ENCODERS, RECURRENTS, ModelConfig

__all__ = ['ENCODERS', 'RECURRENTS', 'DepthNet', 'ModelConfig', 'build_model', 'count_parameters']


def _ch(c: float, width: float) -> int:
    """Channels scaled by ``width``, rounded to a multiple of 8 (at least 8)."""
    return max(8, int(c * width + 4) // 8 * 8)


def _conv_bn(
    cin: int, cout: int, k: int, s: int, act: nn.Module, *, groups: int = 1
) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, k, s, k // 2, groups=groups, bias=False), nn.BatchNorm2d(cout), act
    )


class TRefNet(nn.Module):
    """Thermal refinement: a residual contrast mapping of the [0, 1] frame, out in [0, 1].

    The last layer starts at zero, so an untrained T-RefNet is a fixed sigmoid contrast
    stretch of its input; training adds the learnt denoising and edge enhancement.

    With ``bins`` it ends in a differentiable equalisation (no parameters): the
    histogram of the refined frame (``bins`` triangular bins over a 4x4-pooled copy) is
    clipped at ``plateau`` times the height of the bin the average pixel sits in,
    accumulated into a tone curve, its slope capped at ``max_gain``, and applied by
    linear interpolation. A room at nearly one temperature beside a few hot objects
    then spans the grey scale instead of a few levels of it, as ORB's FAST threshold
    needs (measured: the sigmoid output alone never initialises ORB-SLAM3 on
    dark_circle). Per frame, like the classical ``equalize`` refiner; trained through
    the depth loss, the convolutions choose what is stretched.
    """

    centres: Tensor

    def __init__(
        self, channels: int, *, bins: int = 0, plateau: float = 8.0, max_gain: float = 256.0
    ) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(1, channels, 3, 1, 1),
            nn.ReLU(inplace=True),
            nn.Conv2d(channels, channels, 3, 1, 1),
            nn.ReLU(inplace=True),
            nn.Conv2d(channels, 1, 3, 1, 1),
        )
        last = self.body[-1]
        assert isinstance(last, nn.Conv2d)
        nn.init.zeros_(last.weight)
        nn.init.zeros_(last.bias)  # type: ignore[arg-type]
        self.bins = bins
        self.plateau = plateau
        self.max_gain = max_gain
        self.register_buffer(
            'centres', torch.linspace(0.0, 1.0, max(bins, 2)).reshape(1, -1, 1, 1), persistent=False
        )

    def forward(self, x: Tensor) -> Tensor:
        y = torch.sigmoid(6.0 * (x - 0.5) + self.body(x))
        return self.equalise(y) if self.bins else y

    def equalise(self, y: Tensor) -> Tensor:
        """The equalised (B, 1, H, W) image in [0, 1]; see the class docstring."""
        k = self.bins - 1
        small = F.avg_pool2d(y, 4, ceil_mode=True)
        weights = F.relu(1.0 - (small - self.centres).abs() * k)  # (B, bins, h, w)
        hist = weights.mean(dim=(2, 3))  # (B, bins), sums to 1
        limit = self.plateau * (hist * hist).sum(1, keepdim=True) / hist.sum(1, keepdim=True)
        clipped = torch.minimum(hist, limit)
        cum = torch.cumsum(clipped, 1)
        kept = cum[:, -1:]
        # Equalisation gives bin b a slope of k * b / kept; a larger denominator caps it,
        # and the curve stays centred on mid-grey.
        denom = torch.maximum(kept, k * clipped.amax(1, keepdim=True) / self.max_gain)
        curve = (cum - 0.5 * clipped) / denom + 0.5 * (1.0 - kept / denom)
        pos = (y * k).clamp(0.0, float(k)).flatten(1)
        lo = torch.floor(pos).clamp(max=k - 1)
        frac = pos - lo
        index = lo.long()
        at_lo = torch.gather(curve, 1, index)
        at_hi = torch.gather(curve, 1, index + 1)
        out = at_lo + (at_hi - at_lo) * frac
        return out.reshape(y.shape).clamp(0.0, 1.0)


class _SqueezeExcite(nn.Module):
    def __init__(self, channels: int, squeezed: int) -> None:
        super().__init__()
        self.reduce = nn.Conv2d(channels, squeezed, 1)
        self.expand = nn.Conv2d(squeezed, channels, 1)

    def forward(self, x: Tensor) -> Tensor:
        s = F.adaptive_avg_pool2d(x, 1)
        return x * torch.sigmoid(self.expand(F.silu(self.reduce(s))))


class _InvertedResidual(nn.Module):
    """MBConv (EfficientNet, with SE and SiLU) or MobileNetV2 block (no SE, ReLU6)."""

    def __init__(
        self, cin: int, cout: int, *, expand: int, kernel: int, stride: int, se: bool
    ) -> None:
        super().__init__()
        mid = cin * expand
        act: type[nn.Module] = nn.SiLU if se else nn.ReLU6
        layers: list[nn.Module] = []
        if expand != 1:
            layers.append(_conv_bn(cin, mid, 1, 1, act()))
        layers.append(_conv_bn(mid, mid, kernel, stride, act(), groups=mid))
        if se:
            layers.append(_SqueezeExcite(mid, max(1, cin // 4)))
        layers += [nn.Conv2d(mid, cout, 1, bias=False), nn.BatchNorm2d(cout)]
        self.block = nn.Sequential(*layers)
        self.residual = stride == 1 and cin == cout

    def forward(self, x: Tensor) -> Tensor:
        y: Tensor = self.block(x)
        return x + y if self.residual else y


# (expand, channels, repeats, stride, kernel) per stage, as published.
_B0_STAGES = [
    (1, 16, 1, 1, 3),
    (6, 24, 2, 2, 3),
    (6, 40, 2, 2, 5),
    (6, 80, 3, 2, 3),
    (6, 112, 3, 1, 5),
    (6, 192, 4, 2, 5),
    (6, 320, 1, 1, 3),
]
_MOBILENET_V2_STAGES = [
    (1, 16, 1, 1, 3),
    (6, 24, 2, 2, 3),
    (6, 32, 3, 2, 3),
    (6, 64, 4, 2, 3),
    (6, 96, 3, 1, 3),
    (6, 160, 3, 2, 3),
    (6, 320, 1, 1, 3),
]


class _MBEncoder(nn.Module):
    """EfficientNet-B0 or MobileNetV2 trunk; features at strides 2, 4, 8, 16 and 32."""

    def __init__(
        self,
        stages: list[tuple[int, int, int, int, int]],
        *,
        width: float,
        depth_mult: float,
        se: bool,
    ) -> None:
        super().__init__()
        act: nn.Module = nn.SiLU() if se else nn.ReLU6()
        stem = _ch(32, width)
        self.stem = _conv_bn(1, stem, 3, 2, act)
        self.stages = nn.ModuleList()
        cin = stem
        self.channels: list[int] = []
        self.taps: list[int] = []
        for i, (expand, c, repeats, stride, kernel) in enumerate(stages):
            cout = _ch(c, width)
            n = max(1, math.ceil(repeats * depth_mult))
            blocks = [
                _InvertedResidual(
                    cin if j == 0 else cout,
                    cout,
                    expand=expand,
                    kernel=kernel,
                    stride=stride if j == 0 else 1,
                    se=se,
                )
                for j in range(n)
            ]
            self.stages.append(nn.Sequential(*blocks))
            cin = cout
            # Tap the last stage of each resolution.
            nxt = stages[i + 1][3] if i + 1 < len(stages) else 2
            if nxt == 2:
                self.taps.append(i)
                self.channels.append(cout)

    def forward(self, x: Tensor) -> list[Tensor]:
        x = self.stem(x)
        feats: list[Tensor] = []
        for i, stage in enumerate(self.stages):
            x = stage(x)
            if i in self.taps:
                feats.append(x)
        return feats


class _BasicBlock(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int) -> None:
        super().__init__()
        self.conv1 = _conv_bn(cin, cout, 3, stride, nn.ReLU(inplace=True))
        self.conv2 = nn.Sequential(nn.Conv2d(cout, cout, 3, 1, 1, bias=False), nn.BatchNorm2d(cout))
        self.down = (
            nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))
            if stride != 1 or cin != cout
            else nn.Identity()
        )

    def forward(self, x: Tensor) -> Tensor:
        return F.relu(self.conv2(self.conv1(x)) + self.down(x))


class _ResNet8(nn.Module):
    """ResNet-8: a stride-2 stem and three basic blocks (7 convolutions); strides 2..16."""

    def __init__(self, *, width: float) -> None:
        super().__init__()
        c = [_ch(32, width), _ch(64, width), _ch(128, width), _ch(256, width)]
        self.stem = _conv_bn(1, c[0], 3, 2, nn.ReLU(inplace=True))
        self.blocks = nn.ModuleList(_BasicBlock(c[i], c[i + 1], 2) for i in range(3))
        self.channels = c

    def forward(self, x: Tensor) -> list[Tensor]:
        x = self.stem(x)
        feats = [x]
        for block in self.blocks:
            x = block(x)
            feats.append(x)
        return feats


class ConvGRU(nn.Module):
    """A convolutional GRU over the bottleneck; its output is added back to the features."""

    state_names = ('gru_h',)

    def __init__(self, channels: int, hidden: int) -> None:
        super().__init__()
        self.hidden = hidden
        self.gates = nn.Conv2d(channels + hidden, 2 * hidden, 3, 1, 1)
        self.candidate = nn.Conv2d(channels + hidden, hidden, 3, 1, 1)
        self.readout = nn.Conv2d(hidden, channels, 1)

    def state_shapes(self, h: int, w: int) -> list[tuple[int, ...]]:
        return [(1, self.hidden, h, w)]

    def forward(self, x: Tensor, h: Tensor) -> tuple[Tensor, Tensor]:
        zr = torch.sigmoid(self.gates(torch.cat([x, h], 1)))
        z, r = zr[:, : self.hidden], zr[:, self.hidden :]
        cand = torch.tanh(self.candidate(torch.cat([x, r * h], 1)))
        h_new = (1 - z) * h + z * cand
        return x + self.readout(h_new), h_new


class Reservoir(nn.Module):
    """A fixed random reservoir of leaky-integrate-and-fire neurons at each bottleneck cell.

    Per position, a trainable latent projection (3x3 conv) gives the input u(t); N LIF
    neurons (80 % excitatory, 20 % inhibitory) integrate the current
    I(t) = W_in u(t) + W r(t-1) with a membrane leak (tau_m dV/dt = -V + R_m I,
    discretised as v <- leak v + (1 - leak) I), fire at rate r = sigmoid((v - 1) / 0.2)
    and are softly reset by v <- v - r. W_in and W are fixed (buffers, seeded, W scaled to
    the spectral radius); a trainable 1x1 readout maps r(t) back to the features.

    The firing is a smooth rate rather than a hard spike so that the latent projection
    trains through the reservoir (a Heaviside spike has no gradient) and the export is
    plain ONNX.
    """

    state_names = ('lif_v', 'lif_r')

    def __init__(
        self, channels: int, *, neurons: int, latent: int, leak: float, radius: float, seed: int
    ) -> None:
        super().__init__()
        self.neurons = neurons
        self.leak = leak
        self.project = nn.Sequential(nn.Conv2d(channels, latent, 3, 1, 1), nn.Tanh())
        self.readout = nn.Conv2d(neurons, channels, 1)
        gen = torch.Generator().manual_seed(seed)
        w_in = torch.randn(neurons, latent, generator=gen) / math.sqrt(latent)
        w = torch.rand(neurons, neurons, generator=gen)
        w = w * (torch.rand(neurons, neurons, generator=gen) < 0.25)
        inhibitory = torch.arange(neurons) >= int(0.8 * neurons)
        w[:, inhibitory] *= -4.0  # columns: the presynaptic neuron's sign
        rho = torch.linalg.eigvals(w).abs().max().clamp_min(1e-6)
        w = w * (radius / rho)
        self.register_buffer('w_in', w_in[:, :, None, None].contiguous())
        self.register_buffer('w_rec', w[:, :, None, None].contiguous())

    def state_shapes(self, h: int, w: int) -> list[tuple[int, ...]]:
        return [(1, self.neurons, h, w), (1, self.neurons, h, w)]

    def forward(self, x: Tensor, v: Tensor, r: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        u = self.project(x)
        w_in: Tensor = self.w_in  # type: ignore[assignment]
        w_rec: Tensor = self.w_rec  # type: ignore[assignment]
        current = F.conv2d(u, w_in) + F.conv2d(r, w_rec)
        v = self.leak * v + (1.0 - self.leak) * current
        r_new = torch.sigmoid((v - 1.0) / 0.2)
        v = v - r_new
        return x + self.readout(r_new), v, r_new


class _UpBlock(nn.Module):
    def __init__(self, cin: int, skip: int, cout: int) -> None:
        super().__init__()
        self.conv = nn.Sequential(
            nn.Conv2d(cin + skip, cout, 3, 1, 1),
            nn.ELU(inplace=True),
            nn.Conv2d(cout, cout, 3, 1, 1),
            nn.ELU(inplace=True),
        )

    def forward(self, x: Tensor, skip: Tensor) -> Tensor:
        x = F.interpolate(x, size=skip.shape[-2:], mode='nearest')
        return self.conv(torch.cat([x, skip], 1))  # type: ignore[no-any-return]


class DepthNet(nn.Module):
    """T-RefNet, encoder, recurrent block and decoder; see the module docstring."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.trnet = (
            TRefNet(
                config.trn_channels,
                bins=config.trn_bins,
                plateau=config.trn_plateau,
                max_gain=config.trn_max_gain,
            )
            if config.trn
            else None
        )
        enc: nn.Module
        if config.encoder == 'resnet8':
            enc = _ResNet8(width=config.width)
        else:
            enc = _MBEncoder(
                _B0_STAGES if config.encoder == 'efficientnet_b0' else _MOBILENET_V2_STAGES,
                width=config.width,
                depth_mult=config.depth_mult,
                se=config.encoder == 'efficientnet_b0',
            )
        self.encoder = enc
        channels: list[int] = list(enc.channels)
        bottleneck = channels[-1]
        self.rb: ConvGRU | Reservoir | None
        if config.recurrent == 'convgru':
            self.rb = ConvGRU(bottleneck, config.gru_channels or bottleneck)
        elif config.recurrent == 'reservoir':
            self.rb = Reservoir(
                bottleneck,
                neurons=config.reservoir_neurons,
                latent=config.reservoir_latent,
                leak=config.reservoir_leak,
                radius=config.reservoir_radius,
                seed=config.reservoir_seed,
            )
        else:
            self.rb = None
        dec = [_ch(c, config.decoder_width) for c in (16, 32, 64, 96, 128)][: len(channels)]
        self.up = nn.ModuleList()
        cin = bottleneck
        for level in range(len(channels) - 2, -1, -1):
            self.up.append(_UpBlock(cin, channels[level], dec[level]))
            cin = dec[level]
        self.full = _UpBlock(cin, 1, dec[0])
        self.head = nn.Conv2d(dec[0], 1, 3, 1, 1)
        self.stride = 2 ** (len(channels))
        self.frozen: list[nn.Module] = []

    def part(self, name: str) -> list[nn.Module]:
        """The modules of one of ``config.PARTS`` (empty where the network has none)."""
        modules: dict[str, list[nn.Module | None]] = {
            'trn': [self.trnet],
            'encoder': [self.encoder],
            'recurrent': [self.rb],
            'decoder': [self.up, self.full, self.head],
        }
        return [m for m in modules[name] if m is not None]

    def freeze(self, names: tuple[str, ...]) -> None:
        """Hold the parts ``names`` at their current weights (``[train] freeze``).

        Their parameters stop requiring gradients and their BatchNorms run on their
        running statistics, which then stay as they are (``train()`` keeps them so).
        """
        self.frozen = [m for name in names for m in self.part(name)]
        for m in self.frozen:
            m.requires_grad_(False)
            m.eval()

    def train(self, mode: bool = True) -> DepthNet:
        """As ``nn.Module.train``, leaving frozen parts in eval mode."""
        super().train(mode)
        for m in self.frozen:
            m.eval()
        return self

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the recurrent state tensors (``state_in_<name>`` in ONNX)."""
        return () if self.rb is None else self.rb.state_names

    def bottleneck_size(self, height: int, width: int) -> tuple[int, int]:
        """(h, w) of the bottleneck for an input of ``height`` x ``width``."""
        h, w = height, width
        for _ in range(int(math.log2(self.stride))):
            h, w = (h + 1) // 2, (w + 1) // 2
        return h, w

    def initial_state(
        self, batch: int = 1, height: int | None = None, width: int | None = None
    ) -> list[Tensor]:
        """Zero state tensors for a batch of frames of the given size (default: trained)."""
        if self.rb is None:
            return []
        h, w = self.bottleneck_size(height or self.config.height, width or self.config.width_px)
        device = next(self.parameters()).device
        return [torch.zeros((batch, *s[1:]), device=device) for s in self.rb.state_shapes(h, w)]

    def forward(self, thermal: Tensor, *states: Tensor) -> tuple[Tensor, ...]:
        """(depth, refined, *new_states); ``refined`` only with T-RefNet.

        Args:
            thermal: (B, 1, H, W) min-max normalised raw thermal in [0, 1].
            states: The previous frame's state tensors (``initial_state`` at the start).

        """
        refined = self.trnet(thermal) if self.trnet is not None else thermal
        feats: list[Tensor] = self.encoder(refined)
        x = feats[-1]
        new_states: tuple[Tensor, ...] = ()
        if isinstance(self.rb, ConvGRU):
            x, h = self.rb(x, states[0])
            new_states = (h,)
        elif isinstance(self.rb, Reservoir):
            x, v, r = self.rb(x, states[0], states[1])
            new_states = (v, r)
        for i, block in enumerate(self.up):
            x = block(x, feats[len(feats) - 2 - i])
        x = self.full(x, refined)
        cfg = self.config
        depth = cfg.min_depth + (cfg.max_depth - cfg.min_depth) * torch.sigmoid(self.head(x))
        if self.trnet is None:
            return (depth, *new_states)
        return (depth, refined, *new_states)


def build_model(config: ModelConfig) -> DepthNet:
    """The network ``config`` describes (randomly initialised)."""
    return DepthNet(config)


def count_parameters(module: nn.Module, *, trainable_only: bool = False) -> int:
    """Parameters of ``module``; the reservoir's fixed matrices are buffers, added here."""
    n = sum(p.numel() for p in module.parameters() if p.requires_grad or not trainable_only)
    if not trainable_only:
        n += sum(
            b.numel()
            for name, b in module.named_buffers()
            if name.split('.')[-1] in ('w_in', 'w_rec')
        )
    return n
