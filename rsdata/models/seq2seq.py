"""seq2seq: one LSTM reads the clip then writes the command (S2VT-style, shared weights).

Our reading of the thesis' plain seq2seq baseline, kept distinct from EDNet: a single
LSTMCell runs ``T`` reading steps, input ``[<pad> embedding (zeros), pooled frame]``,
then decoding steps, input ``[word embedding, zero frame]``. The same weights serve both
phases, so the reading state flows straight into decoding. No attention.
"""

from __future__ import annotations

import torch
from torch import Tensor

from rsdata.models.common import CommandModel, Decoder, ModelConfig, State, pooled, register


@register("seq2seq")
class Seq2Seq(CommandModel):
    """Pooled frames and then words through one shared LSTMCell."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__(config)
        # the decoder's per-step context slot carries the frame while reading, zeros after
        self.decoder = Decoder(config, context=config.feature_channels)

    def encode(self, features: Tensor) -> tuple[State, Tensor | None, Tensor | None]:
        frames = self.decoder.drop(pooled(features))
        batch = frames.size(0)
        h = frames.new_zeros(batch, self.config.hidden)
        state = (h, h)
        blank = frames.new_zeros(batch, self.config.embed)  # <pad> embeds to zeros
        for t in range(frames.size(1)):
            state = self.decoder.cell(torch.cat([blank, frames[:, t]], dim=-1), state)
        return state, torch.zeros_like(frames[:, 0]), None
