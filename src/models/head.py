"""The paper's regression head: three dense layers (512, 512, 6) with Tanh and dropout 0.5.

With ``hypotheses = K > 1`` the last layer gives ``K`` rectangles (``6 K``
outputs) and ``K`` confidence logits come beside them, either from the head's
last hidden layer (``confidence=shared``) or from a scoring network of their
own on the backbone features (``confidence=separate``: Linear-Tanh-Dropout-
Linear), which does not have to share its features with the regression.
The output is one tensor: the ``6 K`` rectangle outputs, then the ``K``
logits (none for ``K = 1``, the paper's head, whose weights are unchanged).
"""

from __future__ import annotations

import torch
from torch import nn

from ..errors import ConfigError

ACTIVATIONS = {"tanh": nn.Tanh, "sigmoid": nn.Sigmoid, "identity": nn.Identity, "relu": nn.ReLU}
CONFIDENCE_HEADS = ("shared", "separate")
OUTPUTS = 6        # (x, y, s, c, w, h), Eq. 2


def activation(name: str) -> nn.Module:
    if name not in ACTIVATIONS:
        raise ConfigError(f"unknown activation {name!r}; choose one of {', '.join(ACTIVATIONS)}")
    return ACTIVATIONS[name]()


class GraspHead(nn.Module):
    """Linear(F, 512) -> Tanh -> Dropout -> Linear(512, 512) -> Tanh -> Dropout -> Linear(512, 6K) -> out.

    The paper uses Tanh throughout "because of the image normalisation into
    [-1, 1]" (Section III-A); a Tanh output cannot reach pixel-valued targets,
    which is what ``output_norm`` fixes and ``out_activation=identity``
    separates (the ``fair_ablation`` experiment).
    """

    def __init__(self, in_features: int, hidden: int = 512, dropout: float = 0.5,
                 hidden_activation: str = "tanh", out_activation: str = "tanh", hypotheses: int = 1,
                 confidence: str = "shared"):
        super().__init__()
        if int(hypotheses) < 1:
            raise ConfigError(f"model.head.hypotheses must be >= 1, got {hypotheses}")
        if confidence not in CONFIDENCE_HEADS:
            raise ConfigError(f"unknown model.head.confidence {confidence!r}; choose one of "
                              f"{', '.join(CONFIDENCE_HEADS)}")
        self.hypotheses, self.confidence_kind = int(hypotheses), confidence
        self.net = nn.Sequential(
            nn.Linear(in_features, hidden), activation(hidden_activation), nn.Dropout(dropout),
            nn.Linear(hidden, hidden), activation(hidden_activation), nn.Dropout(dropout),
            nn.Linear(hidden, OUTPUTS * self.hypotheses), activation(out_activation),
        )
        self.confidence: nn.Module | None = None
        if self.hypotheses > 1:
            if confidence == "shared":
                self.confidence = nn.Linear(hidden, self.hypotheses)
            else:
                self.confidence = nn.Sequential(nn.Linear(in_features, hidden), activation(hidden_activation),
                                                nn.Dropout(dropout), nn.Linear(hidden, self.hypotheses))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        if self.confidence is None:
            return self.net(features)
        hidden = self.net[:-2](features)
        rects = self.net[-2:](hidden)
        logits = self.confidence(hidden if self.confidence_kind == "shared" else features)
        return torch.cat([rects, logits], -1)

    def split(self, raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``(rectangles (B, K, 6), logits (B, K) or None)`` of a raw output ``(B, 6K [+ K])``."""
        k = self.hypotheses
        rects = raw[..., :OUTPUTS * k].reshape(*raw.shape[:-1], k, OUTPUTS)
        return rects, (raw[..., OUTPUTS * k:] if k > 1 else None)
