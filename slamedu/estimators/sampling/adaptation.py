"""The warm-up's step-size adaptation: dual averaging (Hoffman and Gelman, 2014)."""
from __future__ import annotations

import math

import numpy as np


class DualAveraging:
    r"""Nesterov's dual averaging of :math:`\log\epsilon` (Hoffman and Gelman, 2014, section 3.2):
    :math:`\log\epsilon_m = \mu - \tfrac{\sqrt m}{\gamma}\bar H_m`,
    :math:`\bar H_m = (1 - \tfrac1{m+t_0})\bar H_{m-1} + \tfrac1{m+t_0}(\delta - \alpha_m)`,
    and the final step size the average :math:`\log\bar\epsilon_m = m^{-\kappa}\log\epsilon_m + (1-m^{-\kappa})\log\bar\epsilon_{m-1}`."""

    def __init__(self, step_size, target: float, gamma: float = 0.05, t0: float = 10.0, kappa: float = 0.75):
        step_size = float(step_size)  # one for all chains, adapted on their mean acceptance
        self.mu, self.target, self.gamma, self.t0, self.kappa = np.log(10 * step_size), target, gamma, t0, kappa
        self.step_size, self.h_bar, self.log_bar, self.m = step_size, 0.0, math.log(step_size), 0

    def update(self, acceptance) -> np.ndarray:
        self.m += 1
        m = self.m
        self.h_bar = self.h_bar + (self.target - float(acceptance) - self.h_bar) / (m + self.t0)
        log_step = self.mu - math.sqrt(m) / self.gamma * self.h_bar
        weight = m ** -self.kappa
        self.log_bar = weight * log_step + (1 - weight) * self.log_bar
        self.step_size = np.exp(log_step)
        return self.step_size

    @property
    def final_step_size(self) -> np.ndarray:
        return np.exp(self.log_bar)
