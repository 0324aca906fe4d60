"""The paper's eq. 7 action map: the spiking actor's 4 rates become the MAV's 3 velocity setpoints.

It is registered as a checkpoint coding (:func:`spikerl.coding.register_coding`) on import, so a
checkpoint of a MAV agent loads wherever :mod:`mav_nav` is imported.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from spikerl.coding import register_coding
from spikerl.validation import check_positive, check_rates

CODING_NAME = "neuro_planner_velocity"  # the name checkpoints store it under


class NeuroPlannerVelocityMap:
    """The paper's eq. 7: 4 rate channels → (v_xy, v_yaw, v_z) velocity setpoints.

    v_xy = α₁(a₁ + a₂) + v_min, v_yaw = α₂(a₂ − a₁), v_z = α₃(a₄ − a₃), with α = (0.225, 1.8,
    0.18) and v_min = 0.05, so v_xy ∈ [0.05, 0.5], v_yaw ∈ [−1.8, 1.8], v_z ∈ [−0.18, 0.18].
    """

    channels = 4

    def __init__(self, alpha: tuple[float, float, float] = (0.225, 1.8, 0.18), v_min: float = 0.05):
        if len(alpha) != 3:
            raise ValueError(f"alpha must hold 3 gains (α₁, α₂, α₃), got {alpha!r}")
        self.alpha = tuple(check_positive(f"alpha[{i}]", a) for i, a in enumerate(alpha))
        if not (isinstance(v_min, (int, float)) and math.isfinite(v_min) and v_min >= 0):
            raise ValueError(f"v_min must be a finite number >= 0, got {v_min!r}")
        self.v_min = float(v_min)
        a1, a2, a3 = self.alpha
        self.low = np.array([v_min, -a2, -a3], dtype=np.float32)
        self.high = np.array([2 * a1 + v_min, a2, a3], dtype=np.float32)

    def spec(self) -> dict:
        """The constructor's arguments as JSON values (:func:`coding_spec`)."""
        return {"alpha": list(self.alpha), "v_min": self.v_min}

    def __call__(self, rates: torch.Tensor) -> torch.Tensor:
        """``[B, 4]`` rates in [0, 1] → ``[B, 3]`` setpoints (v_xy, v_yaw, v_z)."""
        check_rates("rates", rates, self.channels)
        a1, a2, a3 = self.alpha
        # eq. 7
        v_xy = a1 * (rates[:, 0] + rates[:, 1]) + self.v_min
        v_yaw = a2 * (rates[:, 1] - rates[:, 0])
        v_z = a3 * (rates[:, 3] - rates[:, 2])
        return torch.stack((v_xy, v_yaw, v_z), dim=1)

    def metadata(self) -> dict:
        """The map as a deployment reads it (:func:`spikerl.deploy.deployment_metadata`)."""
        return {"name": CODING_NAME, "alpha": list(self.alpha), "v_min": self.v_min, "channels": self.channels,
                "equation": "v_xy = alpha[0]*(a[0] + a[1]) + v_min, v_yaw = alpha[1]*(a[1] - a[0]), "
                            "v_z = alpha[2]*(a[3] - a[2]) (eq. 7)"}


register_coding(CODING_NAME, NeuroPlannerVelocityMap)
