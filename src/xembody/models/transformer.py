"""Transformer over the observation and goal tokens, mean-pooled into the embedding ``z``."""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from xembody.models.sample_noise import SampleNoise, dropout


def sinusoidal_table(length: int, dim: int) -> torch.Tensor:
    """Fixed sinusoidal encodings [length, dim] (Vaswani et al.; odd ``dim`` drops a column)."""
    pos = torch.arange(length, dtype=torch.float32).unsqueeze(1)
    freq = torch.exp(torch.arange(0, dim + 1, 2, dtype=torch.float32) * (-math.log(1e4) / dim))
    table = torch.zeros(length, dim + 1)
    table[:, 0::2] = torch.sin(pos * freq)
    table[:, 1::2] = torch.cos(pos * freq)[:, : table[:, 1::2].shape[1]]
    return table[:, :dim]


class EncoderLayer(nn.Module):
    """A pre-norm transformer encoder layer: the computation and parameter names of
    ``nn.TransformerEncoderLayer(dim, heads, ff_dim, dropout, activation="gelu",
    batch_first=True, norm_first=True)``, with its three dropouts (attention weights, the
    attention output, the feed-forward) drawn per sample when a :class:`SampleNoise` is given.

    ``forward(x, padding_mask, noise)``: x float [B, T, D]; padding_mask bool [B, T] or None
    (True = not attended to) -> float [B, T, D].
    """

    def __init__(self, dim: int, heads: int, ff_dim: int, dropout: float):
        super().__init__()
        self.heads, self.p = heads, dropout
        self.self_attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.linear1, self.linear2 = nn.Linear(dim, ff_dim), nn.Linear(ff_dim, dim)
        self.norm1, self.norm2 = nn.LayerNorm(dim), nn.LayerNorm(dim)

    def forward(self, x: torch.Tensor, padding_mask: torch.Tensor | None,
                noise: SampleNoise | None = None) -> torch.Tensor:
        stochastic = self.training and self.p > 0
        h = self.norm1(x)
        if stochastic:
            h = self._attention(h, padding_mask, noise)
        else:
            h = self.self_attn(h, h, h, key_padding_mask=padding_mask, need_weights=False)[0]
        x = x + dropout(h, self.p, stochastic, noise)
        h = dropout(F.gelu(self.linear1(self.norm2(x))), self.p, stochastic, noise)
        return x + dropout(self.linear2(h), self.p, stochastic, noise)

    def _attention(self, x: torch.Tensor, padding_mask: torch.Tensor | None,
                   noise: SampleNoise | None) -> torch.Tensor:
        # multi-head attention written out, so the dropout of its weights can be per sample
        b, t, d = x.shape
        q, k, v = F.linear(x, self.self_attn.in_proj_weight, self.self_attn.in_proj_bias).view(
            b, t, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)  # 3 x [B, H, T, d/H]
        scores = q @ k.transpose(-1, -2) / math.sqrt(d // self.heads)  # [B, H, T, T]
        if padding_mask is not None:
            scores = scores.masked_fill(padding_mask[:, None, None, :], float("-inf"))
        weights = dropout(scores.softmax(dim=-1), self.p, True, noise)
        out = (weights @ v).transpose(1, 2).reshape(b, t, d)
        return self.self_attn.out_proj(out)


class TokenEncoder(nn.Module):
    """``layers`` :class:`EncoderLayer` and a final LayerNorm (the state dict keys of
    ``nn.TransformerEncoder``: ``layers.N.*`` and ``norm.*``)."""

    def __init__(self, dim: int, heads: int, layers: int, ff_dim: int, dropout: float):
        super().__init__()
        self.layers = nn.ModuleList(EncoderLayer(dim, heads, ff_dim, dropout)
                                    for _ in range(layers))
        self.norm = nn.LayerNorm(dim)

    def forward(self, x: torch.Tensor, padding_mask: torch.Tensor | None,
                noise: SampleNoise | None = None) -> torch.Tensor:
        for layer in self.layers:
            x = layer(x, padding_mask, noise)
        return self.norm(x)


class TokenTransformer(nn.Module):
    """Pre-norm transformer encoder with positional encoding and masked mean pooling.

    ``forward(tokens, padding_mask, noise=None)``: tokens float [B, T, D]; padding_mask bool
    [B, T] (True = hidden: neither attended to nor pooled) or None; ``noise`` the per-sample
    dropout draws of a training forward (:class:`SampleNoise`; None: the global RNG) -> z
    float [B, D], the mean of the output tokens over the visible positions.
    """

    def __init__(self, num_tokens: int, dim: int, heads: int, layers: int, ff_dim: int,
                 dropout: float, positional_encoding: str):
        super().__init__()
        if positional_encoding == "learned":
            self.pos = nn.Parameter(torch.randn(1, num_tokens, dim) * 0.02)
        else:
            self.register_buffer("pos", sinusoidal_table(num_tokens, dim).unsqueeze(0),
                                 persistent=False)
        self.encoder = TokenEncoder(dim, heads, layers, ff_dim, dropout)

    def forward(self, tokens: torch.Tensor, padding_mask: torch.Tensor | None,
                noise: SampleNoise | None = None) -> torch.Tensor:
        h = self.encoder(tokens + self.pos, padding_mask, noise)
        if padding_mask is None:
            return h.mean(dim=1)
        visible = (~padding_mask).unsqueeze(-1).to(h.dtype)
        return (h * visible).sum(dim=1) / visible.sum(dim=1)
