"""The paper's regression head: three dense layers (512, 512, 6) with Tanh and dropout 0.5."""

from __future__ import annotations

from torch import nn

ACTIVATIONS = {"tanh": nn.Tanh, "sigmoid": nn.Sigmoid, "identity": nn.Identity, "relu": nn.ReLU}


def activation(name: str) -> nn.Module:
    if name not in ACTIVATIONS:
        raise ValueError(f"unknown activation {name!r}; choose one of {', '.join(ACTIVATIONS)}")
    return ACTIVATIONS[name]()


class GraspHead(nn.Module):
    """Linear(F, 512) -> Tanh -> Dropout -> Linear(512, 512) -> Tanh -> Dropout -> Linear(512, 6) -> out.

    The paper uses Tanh throughout "because of the image normalisation into
    [-1, 1]" (Section III-A); a Tanh output cannot reach pixel-valued targets,
    which is what ``output_norm`` fixes and ``out_activation=identity``
    separates (the ``fair_ablation`` experiment).
    """

    def __init__(self, in_features: int, hidden: int = 512, dropout: float = 0.5,
                 hidden_activation: str = "tanh", out_activation: str = "tanh", outputs: int = 6):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(in_features, hidden), activation(hidden_activation), nn.Dropout(dropout),
            nn.Linear(hidden, hidden), activation(hidden_activation), nn.Dropout(dropout),
            nn.Linear(hidden, outputs), activation(out_activation),
        )

    def forward(self, features):
        return self.net(features)
