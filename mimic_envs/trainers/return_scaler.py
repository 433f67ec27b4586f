"""`ReturnScaler`: rewards divided by a running standard deviation of the discounted return.

What SB3's ``VecNormalize(norm_reward=True)`` and Gymnasium's ``NormalizeReward`` do, over
torchrl batches: each robot carries its discounted return ``G = gamma * G + r`` (restarted when
its episode ends); the variance of ``G`` over every robot and step seen so far scales the
rewards, so the value targets stay near unit scale whatever the reward's size.
"""

from __future__ import annotations

import torch

__all__ = ["ReturnScaler"]


class ReturnScaler:
    """Scale batches of rewards (robots, time) by the running std of the discounted return.

    Args:
        gamma: the discount of the return.
        epsilon: added to the variance before the square root.
        clip: scaled rewards are clipped to +-this (SB3's ``VecNormalize`` default).
    """

    def __init__(self, gamma: float, epsilon: float = 1e-8, clip: float = 10.0) -> None:
        self.gamma, self.epsilon, self.clip = gamma, epsilon, clip
        self._ret: torch.Tensor | None = None
        self._count, self._mean, self._m2 = 0, 0.0, 0.0

    @property
    def std(self) -> float:
        """The current scale (1 before any reward was seen)."""
        if self._count < 2:
            return 1.0
        return float((self._m2 / self._count + self.epsilon) ** 0.5)

    def __call__(self, reward: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        """``reward`` (robots, time) divided by the scale after this batch's returns are
        counted, clipped to +-``clip``; ``done`` (robots, time) marks the steps that end an
        episode."""
        if self._ret is None or self._ret.shape[0] != reward.shape[0]:
            self._ret = torch.zeros(reward.shape[0], dtype=torch.float64, device=reward.device)
        returns = torch.empty(reward.shape, dtype=torch.float64, device=reward.device)
        for t in range(reward.shape[1]):
            self._ret = self._ret * self.gamma + reward[:, t]
            returns[:, t] = self._ret
            self._ret = torch.where(done[:, t], 0.0, self._ret)
        self._update(returns.reshape(-1))
        return (reward / self.std).clamp(-self.clip, self.clip)

    def _update(self, x: torch.Tensor) -> None:
        """Chan's parallel update of the running mean and sum of squared deviations."""
        n, mean = x.numel(), float(x.mean())
        m2 = float(((x - mean) ** 2).sum())
        total = self._count + n
        delta = mean - self._mean
        self._m2 += m2 + delta * delta * self._count * n / total
        self._mean += delta * n / total
        self._count = total
