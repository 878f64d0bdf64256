"""Coloured (temporally correlated) noise: power spectral density ~ 1 / f^beta along time.

beta = 0 is white noise (the Gaussian sampler), 1 pink, 2 red/Brownian; iCEM (Pinneri et
al., 2020) found beta of 2 to 4 good for MPC of robots, because low frequencies dominate
and consecutive controls move together.

Generation (Timmer & Koenig, 1995), per sample n and control a: draw complex Gaussian
Fourier coefficients ``X_k = s_k (re_k + i im_k)`` on the rfft grid of length L, with
amplitudes ``s_k = max(f_k, f_min)^(-beta / 2)``, transform back with ``irfft`` and keep
the first H steps. ``L = oversample * H``: the inverse FFT makes a *periodic* sequence,
whose last step would be as correlated with its first as neighbours are; cutting a longer
period removes that wrap-around. The result is divided by its exact marginal standard
deviation, ``sqrt(s_0^2 + 4 sum_{0<k<L/2} s_k^2 + s_{L/2}^2) / L`` (the DC and Nyquist
coefficients are real), so every step is exactly unit-variance in distribution, as the
Sampler interface requires.

Shapes: N samples, H horizon, A controls; the output is (N, H, A).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from l2o.config import ConfigError
from l2o.samplers.base import Sampler

__all__ = ["ColoredNoiseConfig", "ColoredNoiseSampler", "amplitudes", "marginal_std"]
__version__ = "0.1.0"


def amplitudes(length: int, beta: float, fmin: float = 0.0) -> torch.Tensor:
    """Fourier amplitudes s_k on the rfft grid of ``length`` steps, (length // 2 + 1,), float64.

    Frequencies are in cycles per step, 0 ... 0.5; below ``max(fmin, 1 / length)`` the
    spectrum is flat, which also gives the zero frequency a finite amplitude.
    """
    freqs = torch.fft.rfftfreq(length, dtype=torch.float64)
    cutoff = max(fmin, 1.0 / length)
    return freqs.clamp_min(cutoff).pow(-beta / 2.0)


def marginal_std(s: torch.Tensor, length: int) -> float:
    """Standard deviation of every step of ``irfft(s * (re + i im), n=length)``."""
    weights = torch.full_like(s, 4.0)  # a complex coefficient counts twice, re and im
    weights[0] = 1.0
    if length % 2 == 0:
        weights[-1] = 1.0  # Nyquist: real only
    return float((weights * s**2).sum().sqrt() / length)


@dataclass
class ColoredNoiseConfig:
    """Parameters of :class:`ColoredNoiseSampler`."""

    beta: float = 1.0
    """Spectral exponent: PSD ~ 1 / f^beta (0 white, 1 pink, 2 red)."""
    fmin: float = 0.0
    """Low-frequency cutoff in cycles per step (0: 1 / (oversample * H))."""
    oversample: int = 2
    """Generate this many horizons and keep the first (removes the FFT's wrap-around)."""
    fixed: bool = False
    """Draw one set and reuse it every step (True), or draw afresh each step (False)."""

    def __post_init__(self):
        if self.beta < 0:
            raise ConfigError(f"beta must be >= 0, got {self.beta}")
        if not 0.0 <= self.fmin <= 0.5:
            raise ConfigError(f"fmin must be in [0, 0.5] cycles per step, got {self.fmin}")
        if self.oversample < 1:
            raise ConfigError(f"oversample must be >= 1, got {self.oversample}")


class ColoredNoiseSampler(Sampler):
    """Unit-variance 1/f^beta noise along the horizon, independent across samples and
    controls; (N, H, A)."""

    Config = ColoredNoiseConfig

    def __init__(self, config: ColoredNoiseConfig, num_samples, horizon, action_dim, seed=0):
        super().__init__(config, num_samples, horizon, action_dim, seed)
        self.fixed = config.fixed
        self.length = config.oversample * horizon
        s = amplitudes(self.length, config.beta, config.fmin)
        self.scale = s / marginal_std(s, self.length)  # (F,)

    def _generate(self, generator: torch.Generator) -> torch.Tensor:
        n, a, f = self.num_samples, self.action_dim, self.scale.shape[0]
        z = torch.randn((n, a, f, 2), generator=generator, dtype=torch.float64)
        coeffs = torch.complex(z[..., 0], z[..., 1]) * self.scale  # (N, A, F)
        series = torch.fft.irfft(coeffs, n=self.length, dim=-1)  # (N, A, L)
        return series[..., : self.horizon].transpose(1, 2).contiguous()  # (N, H, A)
