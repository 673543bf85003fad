"""attn-seq2seq(-cat): an encoder LSTM that looks *where* in each frame before reading it.

At frame ``t`` additive spatial attention over the ``h*w`` grid, conditioned on the
encoder's previous hidden state ``h_{t-1}``, gives an attended vector ``[C]`` that is the
encoder LSTMCell's input. The final ``(h, c)`` initialises the decoder. ``-cat`` also
concatenates the encoder's last hidden state with the word embedding at every decoding
step, so the decoder never loses sight of the clip summary.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from rsdata.models.common import CommandModel, Decoder, ModelConfig, SpatialAttention, State, register


@register("attn-seq2seq")
class AttnSeq2Seq(CommandModel):
    """Spatially attended frames → LSTMCell encoder → LSTM decoder."""

    concat: bool = False

    def __init__(self, config: ModelConfig) -> None:
        super().__init__(config)
        self.attend = SpatialAttention(config.feature_channels, config.hidden, config.attention)
        self.encoder = nn.LSTMCell(config.feature_channels, config.hidden)
        self.drop = nn.Dropout(config.dropout)
        self.decoder = Decoder(config, context=config.hidden if self.concat else 0)

    def encode(self, features: Tensor) -> tuple[State, Tensor | None, Tensor | None]:
        batch, frames = features.shape[:2]
        grids = features.flatten(3).transpose(2, 3)  # [B, T, h*w, C]
        h = features.new_zeros(batch, self.config.hidden)
        state, weights = (h, h), []
        for t in range(frames):
            attended, alpha = self.attend(grids[:, t], state[0])
            state = self.encoder(self.drop(attended), state)
            weights.append(alpha)
        return state, (state[0] if self.concat else None), torch.stack(weights, dim=1)


@register("attn-seq2seq-cat")
class AttnSeq2SeqCat(AttnSeq2Seq):
    """attn-seq2seq whose decoder sees ``[word embedding, encoder's last h]`` every step."""

    concat = True
