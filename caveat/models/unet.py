"""Conditional 1-D temporal U-Net noise predictor with FiLM (Chi et al., diffusion_policy).

Convolutions run along the plan's time axis (H waypoints, 4 channels). Every residual block is
modulated by FiLM: a linear map of the condition (the GRU state h concatenated with the
diffusion-step embedding) gives a per-channel scale and bias, ``out = scale * out + bias``.
"""

from __future__ import annotations

import math

import torch
from torch import nn


class SinusoidalEmbedding(nn.Module):
    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half, device=t.device) / max(half - 1, 1))
        arg = t.float()[:, None] * freqs[None]
        return torch.cat([arg.sin(), arg.cos()], dim=-1)


def _groups(c: int, g: int) -> int:
    g = max(1, min(g, c))
    while c % g:
        g -= 1
    return g


class ConvBlock(nn.Sequential):
    def __init__(self, c_in: int, c_out: int, kernel: int, groups: int) -> None:
        super().__init__(nn.Conv1d(c_in, c_out, kernel, padding=kernel // 2),
                         nn.GroupNorm(_groups(c_out, groups), c_out), nn.Mish())


class FiLMResidualBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel: int, groups: int) -> None:
        super().__init__()
        self.block1 = ConvBlock(c_in, c_out, kernel, groups)
        self.block2 = ConvBlock(c_out, c_out, kernel, groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.skip = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()
        self.c_out = c_out

    def forward(self, x: torch.Tensor, cond: torch.Tensor | None, film: torch.Tensor | None = None) -> torch.Tensor:
        """``film`` (B, 2 C): precomputed FiLM parameters (see :meth:`ConditionalUnet1D.prepare`)."""
        out = self.block1(x)
        f = self.film(cond) if film is None else film
        scale, bias = f.view(-1, 2, self.c_out, 1).unbind(1)
        out = scale * out + bias
        return self.block2(out) + self.skip(x)


class ConditionalUnet1D(nn.Module):
    """eps_theta(x_k, k, h): x (B, H, A), k (B,), h (B, cond_dim) -> (B, H, A).

    Levels ``dims`` (each: two FiLM residual blocks, then a stride-2 downsampling except the last);
    the horizon must be divisible by 2 ** (len(dims) - 1).
    """

    def __init__(self, action_dim: int, cond_dim: int, dims: list[int], kernel: int = 5, groups: int = 8,
                 step_dim: int = 128) -> None:
        super().__init__()
        self.step = nn.Sequential(SinusoidalEmbedding(step_dim), nn.Linear(step_dim, 4 * step_dim), nn.Mish(),
                                  nn.Linear(4 * step_dim, step_dim))
        cdim = cond_dim + step_dim
        chans = [action_dim, *dims]
        self.down = nn.ModuleList()
        for i, (a, b) in enumerate(zip(chans[:-1], chans[1:], strict=True)):
            last = i == len(dims) - 1
            self.down.append(nn.ModuleList([
                FiLMResidualBlock(a, b, cdim, kernel, groups), FiLMResidualBlock(b, b, cdim, kernel, groups),
                nn.Conv1d(b, b, 3, stride=2, padding=1) if not last else nn.Identity()]))
        mid = dims[-1]
        self.mid = nn.ModuleList([FiLMResidualBlock(mid, mid, cdim, kernel, groups),
                                  FiLMResidualBlock(mid, mid, cdim, kernel, groups)])
        self.up = nn.ModuleList()
        for a, b in reversed(list(zip(dims[:-1], dims[1:], strict=True))):
            self.up.append(nn.ModuleList([
                FiLMResidualBlock(2 * b, a, cdim, kernel, groups), FiLMResidualBlock(a, a, cdim, kernel, groups),
                nn.ConvTranspose1d(a, a, 4, stride=2, padding=1)]))
        self.final = nn.Sequential(ConvBlock(dims[0], dims[0], kernel, groups), nn.Conv1d(dims[0], action_dim, 1))
        self.levels = len(dims)
        self.action_dim, self.cond_dim = action_dim, cond_dim
        self.film_sizes = [2 * blk.c_out for blk in self.blocks()]  # widths of prepare's FiLM parameters, per block

    def blocks(self) -> list[FiLMResidualBlock]:
        out = []
        for r1, r2, _ in self.down:
            out += [r1, r2]
        out += list(self.mid)
        for r1, r2, _ in self.up:
            out += [r1, r2]
        return out

    def forward(self, x: torch.Tensor, k: torch.Tensor | None, cond: torch.Tensor | None,
                films: torch.Tensor | None = None) -> torch.Tensor:
        """``films`` (B, F): one step's FiLM parameters from :meth:`prepare` (then ``k`` and ``cond`` are
        unused)."""
        if x.shape[1] % (2 ** (self.levels - 1)):
            raise ValueError(f"horizon {x.shape[1]} is not divisible by 2^{self.levels - 1} (U-Net levels)")
        c = torch.cat([cond, self.step(k)], dim=-1) if films is None else None
        f = iter(films.split(self.film_sizes, dim=-1)) if films is not None else None

        def run(block, h):
            return block(h, c, next(f) if f is not None else None)

        h = x.transpose(1, 2)  # (B, A, H)
        skips = []
        for r1, r2, down in self.down:
            h = run(r2, run(r1, h))
            skips.append(h)
            h = down(h)
        for block in self.mid:
            h = run(block, h)
        for r1, r2, up in self.up:
            h = up(run(r2, run(r1, torch.cat([h, skips.pop()], dim=1))))
        h = self.final(h)
        return h.transpose(1, 2)

    def prepare(self, cond: torch.Tensor, timesteps: torch.Tensor) -> torch.Tensor:
        """FiLM parameters (T, B, F) for every denoising step of one sampling run: ``out[i]`` for step
        ``timesteps[i]``, every block's scale and bias side by side (``film_sizes``). Each block's FiLM
        map is Linear(Mish([h, e])) and Mish acts elementwise, so it splits exactly into a state part
        (constant over the run: computed once) and a diffusion-step part (once per timestep); the
        blocks' maps are stacked into one matrix. Exact, and it saves every FiLM matmul per step."""
        lins = [blk.film[1] for blk in self.blocks()]
        weight, bias = torch.cat([lin.weight for lin in lins]), torch.cat([lin.bias for lin in lins])
        d = cond.shape[-1]
        state = nn.functional.mish(cond) @ weight[:, :d].T + bias  # (B, F)
        step = nn.functional.mish(self.step(timesteps)) @ weight[:, d:].T  # (T, F)
        return state[None] + step[:, None]


class DenseConv1d(nn.Module):
    """A ``Conv1d`` or ``ConvTranspose1d`` at one fixed input length as one matrix product: the same
    linear map, (B, C_in, L) -> (B, C_out, L_out). At batch 1 and the horizon's few waypoints the
    convolution's im2col and dispatch cost far more than its arithmetic; a (C_in L, C_out L_out) matrix
    is small (at most 256 x 256 for ``model=small``) and costs one ``addmm``."""

    def __init__(self, conv: nn.Conv1d | nn.ConvTranspose1d, length: int) -> None:
        super().__init__()
        basis = torch.eye(conv.in_channels * length, dtype=conv.weight.dtype).reshape(-1, conv.in_channels, length)
        with torch.no_grad():  # the map of each unit input, without the bias: the matrix's rows, exactly
            rows = (conv._conv_forward(basis, conv.weight, None) if isinstance(conv, nn.Conv1d)
                    else nn.functional.conv_transpose1d(basis, conv.weight, None, conv.stride, conv.padding,
                                                        conv.output_padding, conv.groups, conv.dilation))
        self.c_out, self.l_out = rows.shape[1], rows.shape[2]
        self.register_buffer("matrix", rows.reshape(basis.shape[0], -1).contiguous())
        bias = conv.bias if conv.bias is not None else torch.zeros(self.c_out)
        self.register_buffer("bias", bias.detach().repeat_interleave(self.l_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.addmm(self.bias, x.reshape(x.shape[0], -1), self.matrix).view(-1, self.c_out, self.l_out)


def dense_convolutions(unet: ConditionalUnet1D, horizon: int) -> ConditionalUnet1D:
    """A copy of ``unet`` for plans of ``horizon`` waypoints whose 1-D convolutions are
    :class:`DenseConv1d` (for inference: the same function up to float rounding, several times faster
    on a CPU at batch 1). Each convolution's input length is read from one forward pass."""
    import copy

    out = copy.deepcopy(unet).eval()
    convs = {name: m for name, m in out.named_modules() if isinstance(m, (nn.Conv1d, nn.ConvTranspose1d))}
    lengths: dict[str, int] = {}

    def record(name: str):
        def hook(module, args) -> None:
            lengths[name] = args[0].shape[-1]
        return hook

    hooks = [m.register_forward_pre_hook(record(name)) for name, m in convs.items()]
    with torch.no_grad():
        out(torch.zeros(1, horizon, out.action_dim), torch.zeros(1, dtype=torch.int64), torch.zeros(1, out.cond_dim))
    for h in hooks:
        h.remove()
    for name, conv in convs.items():
        parent, _, attr = name.rpartition(".")
        setattr(out.get_submodule(parent) if parent else out, attr, DenseConv1d(conv, lengths[name]))
    return out
