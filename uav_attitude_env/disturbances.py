"""External disturbance torque models ``d_i(t)`` (N·m, body frame).

Every model is data of one form: per follower and axis a sum of sinusoids plus a constant
bias, ``d(t) = scale · (bias + Σ_k a_k sin(ν_k t + φ_k)) + noise``, where the optional
Gaussian noise is drawn once per control step from the environment's generator and held
over the step (zero-order hold). The simulator evaluates the sinusoids inside the RK4
stages, so the same compiled path serves every model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = [
    "DisturbanceModel",
    "paper_disturbance",
    "random_sinusoid_disturbance",
    "constant_disturbance",
    "no_disturbance",
]


@njit(inline="always", cache=True, error_model="numpy")
def sinusoid_axis(amp, freq, phase, t):
    s = 0.0
    for k in range(amp.shape[0]):
        s += amp[k] * np.sin(freq[k] * t + phase[k])
    return s


def _arr(x, name: str) -> NDArray[np.float64]:
    a = np.array(x, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"DisturbanceModel.{name}: contains NaN or inf")
    a.setflags(write=False)
    return a


#: largest disturbance amplitude, bias or noise accepted, N·m
MAX_TORQUE = 1e9


@dataclass(frozen=True, eq=False)
class DisturbanceModel:
    """Validated disturbance torque model for N followers.

    Attributes:
        kind: label for provenance ("paper2022", "random", "constant", "none", ...).
        amplitude: ``(N, 3, K)`` sinusoid amplitudes, N·m.
        frequency: ``(N, 3, K)`` angular frequencies, rad/s.
        phase: ``(N, 3, K)`` phases, rad.
        bias: ``(N, 3)`` constant torque, N·m.
        scale: multiplies amplitudes and bias (not the noise); ``≥ 0``.
        noise_std: std of the held Gaussian torque noise, N·m; ``≥ 0``.
    """

    kind: str
    amplitude: NDArray[np.float64]
    frequency: NDArray[np.float64]
    phase: NDArray[np.float64]
    bias: NDArray[np.float64]
    scale: float = 1.0
    noise_std: float = 0.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "frequency", "phase", "bias"):
            object.__setattr__(self, name, _arr(getattr(self, name), name))
        if self.amplitude.ndim != 3 or self.amplitude.shape[1] != 3:
            raise ValueError(
                f"DisturbanceModel.amplitude: expected shape (N, 3, K), got {self.amplitude.shape}"
            )
        for name in ("frequency", "phase"):
            if getattr(self, name).shape != self.amplitude.shape:
                raise ValueError(
                    f"DisturbanceModel.{name}: shape {getattr(self, name).shape} does not match "
                    f"amplitude {self.amplitude.shape}"
                )
        if self.bias.shape != (self.amplitude.shape[0], 3):
            raise ValueError(
                f"DisturbanceModel.bias: expected shape ({self.amplitude.shape[0]}, 3), "
                f"got {self.bias.shape}"
            )
        if np.abs(self.amplitude).max(initial=0.0) > MAX_TORQUE or \
                np.abs(self.bias).max(initial=0.0) > MAX_TORQUE:
            raise ValueError(f"DisturbanceModel: amplitudes and bias must be <= {MAX_TORQUE:g} N·m")
        for name, hi in (("scale", 1e6), ("noise_std", MAX_TORQUE)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ValueError(f"DisturbanceModel.{name}: must be a number, got {v!r}")
            v = float(v)
            if not np.isfinite(v) or not 0 <= v <= hi:
                raise ValueError(f"DisturbanceModel.{name}: must be finite and in [0, {hi:g}], "
                                 f"got {v}")
            object.__setattr__(self, name, v)

    @property
    def num_followers(self) -> int:
        return int(self.amplitude.shape[0])

    def scaled(self) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """``(amplitude, frequency, phase, bias)`` with ``scale`` folded in."""
        return (self.scale * self.amplitude, self.frequency, self.phase, self.scale * self.bias)

    def to_dict(self) -> dict:
        return {
            "kind": self.kind,
            "amplitude": self.amplitude.tolist(),
            "frequency": self.frequency.tolist(),
            "phase": self.phase.tolist(),
            "bias": self.bias.tolist(),
            "scale": self.scale,
            "noise_std": self.noise_std,
        }

    @classmethod
    def from_dict(cls, d: dict) -> DisturbanceModel:
        return cls(**d)


# The four sets of the paper's Section 4 (docs/spec.md §B.1); cos x = sin(x + π/2).
_PAPER_AMP = np.array(
    [[0.5, -0.6, 0.8], [0.5, -0.6, -0.8], [0.5, -0.6, 0.8], [0.5, -0.6, 0.8]]
)
_PAPER_FREQ = np.array([np.pi / 10, np.pi / 5, np.pi / 6])
_PAPER_IS_COS = np.array(
    [[0, 1, 0], [1, 1, 0], [0, 1, 1], [1, 1, 0]], dtype=bool
)


def paper_disturbance(num_followers: int = 4, scale: float = 1.0, noise_std: float = 0.0) -> DisturbanceModel:
    """The paper's sinusoids d_1..d_4 (Section 4); for N ≠ 4 the sets repeat cyclically."""
    idx = np.arange(num_followers) % 4
    amp = _PAPER_AMP[idx][..., None]
    freq = np.broadcast_to(_PAPER_FREQ, (num_followers, 3))[..., None]
    phase = np.where(_PAPER_IS_COS[idx], np.pi / 2, 0.0)[..., None]
    return DisturbanceModel(
        "paper2022", amp, freq, phase, np.zeros((num_followers, 3)), scale, noise_std
    )


def random_sinusoid_disturbance(
    rng: np.random.Generator,
    num_followers: int,
    n_terms: int = 3,
    max_amplitude: float = 0.8,
    frequency_range: tuple[float, float] = (0.1, 1.0),
    max_bias: float = 0.0,
    scale: float = 1.0,
    noise_std: float = 0.0,
) -> DisturbanceModel:
    """Seeded random sum of ``n_terms`` sinusoids per axis (N·m, rad/s), for any N.

    Amplitudes ``U(−a, a)/√n_terms`` so the peak scale is comparable to the paper's.
    """
    if n_terms < 1:
        raise ValueError(f"random_sinusoid_disturbance: n_terms must be >= 1, got {n_terms}")
    lo, hi = frequency_range
    if not 0 < lo <= hi:
        raise ValueError(f"random_sinusoid_disturbance: bad frequency_range {frequency_range}")
    shape = (num_followers, 3, n_terms)
    amp = rng.uniform(-max_amplitude, max_amplitude, shape) / np.sqrt(n_terms)
    freq = rng.uniform(lo, hi, shape)
    phase = rng.uniform(0.0, 2 * np.pi, shape)
    bias = rng.uniform(-max_bias, max_bias, (num_followers, 3))
    return DisturbanceModel("random", amp, freq, phase, bias, scale, noise_std)


def constant_disturbance(bias, scale: float = 1.0, noise_std: float = 0.0) -> DisturbanceModel:
    """A constant torque ``bias`` of shape ``(N, 3)`` (N·m)."""
    b = np.asarray(bias, dtype=np.float64)
    if b.ndim != 2 or b.shape[1] != 3:
        raise ValueError(f"constant_disturbance: bias must have shape (N, 3), got {b.shape}")
    z = np.zeros(b.shape + (1,))
    return DisturbanceModel("constant", z, z, z, b, scale, noise_std)


def no_disturbance(num_followers: int, scale: float = 1.0, noise_std: float = 0.0) -> DisturbanceModel:
    """No deterministic disturbance (optionally only held Gaussian noise).

    ``scale`` is accepted for a uniform signature; it multiplies zero.
    """
    z = np.zeros((num_followers, 3, 1))
    return DisturbanceModel("none", z, z, z, np.zeros((num_followers, 3)), scale, noise_std)
