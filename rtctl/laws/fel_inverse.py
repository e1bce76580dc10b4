"""Feedback error learning of the inverse dynamics: the improved FEL design (not the thesis's).

Same scheme as :mod:`rtctl.laws.fel` (thesis 2.47–2.59): ``U = U_f + U_i``, the feedback torque
``U_f`` (PID, gains of pid.py's 3.8–3.11 at bandwidth λ and nominal J) is the teaching signal,
and the network is trained by ``Δw(t) = ρ U_f ∂U_i/∂w + μ Δw(t-1)`` once per control step while
``inp[IN_LEARN] == 1``. What differs, and why:

- Inputs the inverse dynamics is a smooth function of. The plant needs
  ``U* = I(θ_d) θ̈_d + c(θ_d) θ̇_d² + G(θ_d)`` (+ friction(θ̇_d)); I, c and G are periodic in θ,
  so the network sees ``x = [sin θ_d, cos θ_d, θ̇_d/ω_s, θ̈_d/α_s]`` (4 inputs) instead of
  θ_d itself: what it learns on one revolution holds on the next, and a 15-unit network
  represents a smooth function of the circle instead of a 0..12.6 rad ramp.
- A linear output unit ``U_i = u_scale x^O`` (no saturating sigmoid between the hidden layer
  and the torque) and initial weights uniform in [-init, init] (unsaturated hidden units).
- The host's step (default 0.5 ms, PID's) instead of the transputer's 6 ms, so the feedback
  can use the PID bandwidth λ = 2π·20 rad/s, and the learning rate is per step.
- ``U_f`` learning: the same gradient as fel.py (:func:`gradient` here is fel.py's for
  ``N_IN = 4`` inputs), checked against finite differences in the tests.

Calling convention, persistent state (weights and momentum) and non-finite handling are
fel.py's. Weight files are not offered for this design.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from rtctl.laws.base import (
    IN_ALPHA_D,
    IN_DT,
    IN_LEARN,
    IN_OMEGA,
    IN_OMEGA_D,
    IN_THETA,
    IN_THETA_D,
    Design,
    LawSpec,
    require,
)
from rtctl.laws.fel import sigmoid
from rtctl.laws.sliding import clamp

N_IN = 4
N_HID = 15
N_W1 = N_HID * (N_IN + 1)  # w^IH, row k = [w_0k .. w_3k, bias_k]
N_W = N_W1 + N_HID + 1  # + w^HO (15) + output bias

# parameter layout
P_KP, P_KI, P_KD, P_ILIM, P_ULIM, P_RATE, P_MOM, P_USCALE, P_OMS, P_ALS = range(10)
N_PARAMS = 10
# state layout
S_W = 0  # weights (N_W)          -- persistent
S_DW = N_W  # last increments (N_W)  -- persistent (momentum)
S_G = 2 * N_W  # gradient scratch (N_W)
S_YH = 3 * N_W  # hidden activations scratch (N_HID)
S_X = S_YH + N_HID  # network inputs scratch (N_IN)
S_INT = S_X + N_IN  # ∫e dt, rad·s
N_STATE = S_INT + 1

SIGNALS = (
    "e",  # θ_d - θ, rad
    "e_dot",  # θ̇_d - θ̇, rad/s
    "u_fb",  # feedback (teaching) torque U_f, N·m
    "u_ff",  # network feedforward torque U_i, N·m
    "x_out",  # output pre-activation x^O
    "integral",  # ∫e dt, rad·s
    "dw_norm",  # ‖Δw‖ this tick
    "u_raw",  # torque before the clamp, N·m
    "clamped",  # -1/0/+1
)


@dataclass(frozen=True)
class FelInverseParams:
    """Inverse-dynamics FEL parameters (the improved design; see the module docstring)."""

    lam: float = 2.0 * math.pi * 20.0  # rad/s, feedback bandwidth λ (PID's, at the host step)
    zeta: float = 0.707  # damping ratio ζ
    J: float = 0.002  # kg·m², nominal inertia for the feedback gains
    tau_f: float = 0.1  # time-constant factor τ_f of the PID feedback
    i_limit: float = 0.5  # N·m, clamp on |K_i ∫e|
    rate: float = 0.001  # learning rate ρ per control step
    momentum: float = 0.0  # momentum μ
    u_scale: float = 0.25  # N·m, output scaling U_i = u_scale x^O
    omega_scale: float = 0.87  # rad/s, input scale of θ̇_d
    alpha_scale: float = 1.75  # rad/s², input scale of θ̈_d
    init: float = 0.5  # initial weights ~ U[-init, init]
    seed: int = 1  # seed of numpy.random.default_rng for the initial weights
    u_limit: float = 1.0  # N·m, output saturation (match the DAC full scale)

    def validate(self) -> None:
        w = "law.fel-inverse"
        for name in ("lam", "zeta", "J", "tau_f", "i_limit", "u_scale", "u_limit", "init"):
            v = getattr(self, name)
            require(f"{w}.{name}", v, v > 0, "a number > 0")
        for name in ("omega_scale", "alpha_scale"):
            v = getattr(self, name)
            require(f"{w}.{name}", v, v > 0, "a number > 0")
        require(f"{w}.rate", self.rate, 0 <= self.rate < 1, "a number in [0, 1)")
        require(f"{w}.momentum", self.momentum, 0 <= self.momentum < 1, "a number in [0, 1)")
        require(f"{w}.seed", self.seed, 0 <= self.seed < 2**63, "an integer in [0, 2**63)")

    def gains(self) -> tuple[float, float, float]:
        """(K_p N·m/rad, K_i N·m/(rad·s), K_d N·m·s/rad): pid.py's (3.8)–(3.11)."""
        J, lam, z = self.J, self.lam, self.zeta
        tau = 1.0 / (lam * self.tau_f)
        kp = J * (lam**2 * tau + 2 * z * lam) / tau
        return kp, J * lam**2 / tau, J * (1 + 2 * lam * z * tau) / tau


def pack(p: FelInverseParams) -> np.ndarray:
    a = np.zeros(N_PARAMS)
    a[P_KP], a[P_KI], a[P_KD] = p.gains()
    a[P_ILIM], a[P_ULIM] = p.i_limit, p.u_limit
    a[P_RATE], a[P_MOM], a[P_USCALE] = p.rate, p.momentum, p.u_scale
    a[P_OMS], a[P_ALS] = p.omega_scale, p.alpha_scale
    return a


def init_state(p: FelInverseParams) -> np.ndarray:
    st = np.zeros(N_STATE)
    rng = np.random.default_rng(p.seed)
    st[S_W : S_W + N_W] = rng.uniform(-p.init, p.init, N_W)
    return st


def persistent(p: FelInverseParams) -> slice:
    return slice(S_W, S_DW + N_W)


@njit(cache=True)
def inputs(params: np.ndarray, theta_d: float, omega_d: float, alpha_d: float, x: np.ndarray):
    """The network input x = [sin θ_d, cos θ_d, θ̇_d/ω_s, θ̈_d/α_s] (into ``x``)."""
    x[0] = math.sin(theta_d)
    x[1] = math.cos(theta_d)
    x[2] = omega_d / params[P_OMS]
    x[3] = alpha_d / params[P_ALS]


@njit(cache=True)
def forward(w: np.ndarray, x: np.ndarray, yh: np.ndarray) -> float:
    """Output pre-activation x^O for input x (N_IN); hidden outputs into yh (N_HID)."""
    xo = w[N_W1 + N_HID]
    for k in range(N_HID):
        r = k * (N_IN + 1)
        a = w[r + N_IN]
        for j in range(N_IN):
            a += w[r + j] * x[j]
        y = sigmoid(a)
        yh[k] = y
        xo += w[N_W1 + k] * y
    return xo


@njit(cache=True)
def gradient(w: np.ndarray, x: np.ndarray, yh: np.ndarray, delta_o: float, g: np.ndarray) -> None:
    """g = delta_o · ∂x^O/∂w (backpropagation 2.56–2.58), yh from :func:`forward`."""
    for k in range(N_HID):
        y = yh[k]
        g[N_W1 + k] = delta_o * y
        dk = w[N_W1 + k] * delta_o * y * (1.0 - y)
        r = k * (N_IN + 1)
        for j in range(N_IN):
            g[r + j] = dk * x[j]
        g[r + N_IN] = dk
    g[N_W1 + N_HID] = delta_o


@njit(cache=True)
def step(params: np.ndarray, state: np.ndarray, inp: np.ndarray, out: np.ndarray) -> None:
    """One inverse-dynamics FEL step; out = [u, *SIGNALS]."""
    w = state[S_W : S_W + N_W]
    dw = state[S_DW : S_DW + N_W]
    g = state[S_G : S_G + N_W]
    yh = state[S_YH : S_YH + N_HID]
    x = state[S_X : S_X + N_IN]
    dt = inp[IN_DT]
    e = inp[IN_THETA_D] - inp[IN_THETA]
    de = inp[IN_OMEGA_D] - inp[IN_OMEGA]
    u_fb = params[P_KP] * e + params[P_KD] * de
    ki = params[P_KI]
    trial = state[S_INT] + e * dt
    i_term = ki * trial
    ilim = params[P_ILIM]
    if i_term > ilim:
        i_term = ilim
    elif i_term < -ilim:
        i_term = -ilim
    if math.isfinite(i_term):
        state[S_INT] = i_term / ki
    u_fb += i_term
    inputs(params, inp[IN_THETA_D], inp[IN_OMEGA_D], inp[IN_ALPHA_D], x)
    xo = forward(w, x, yh)
    u_scale = params[P_USCALE]
    u_ff = u_scale * xo
    u_raw = u_fb + u_ff
    u, cl = clamp(u_raw, params[P_ULIM])
    norm2 = 0.0
    if inp[IN_LEARN] == 1.0 and math.isfinite(u_raw):
        gradient(w, x, yh, u_fb * u_scale, g)
        rate = params[P_RATE]
        mom = params[P_MOM]
        for i in range(N_W):
            d = rate * g[i] + mom * dw[i]
            dw[i] = d
            w[i] += d
            norm2 += d * d
    out[0] = u
    out[1] = e
    out[2] = de
    out[3] = u_fb
    out[4] = u_ff
    out[5] = xo
    out[6] = state[S_INT]
    out[7] = math.sqrt(norm2)
    out[8] = u_raw
    out[9] = cl


SPEC = LawSpec(
    name="fel-inverse",
    params_type=FelInverseParams,
    step=step,
    pack=pack,
    init_state=init_state,
    signals=SIGNALS,
    default_step_s=0.0005,
    persistent=persistent,
)

IMPROVED = Design(
    "improved",
    "fel-inverse",
    repetitions=25,
    reasoning="The thesis network sees θ_d as a 0..12.6 rad ramp, so nothing learned on one "
    "revolution transfers, and its 6 ms step forces a slow feedback (λ = 2π·8): with "
    "sin/cos θ_d, θ̇_d and θ̈_d as inputs it can represent the inverse dynamics itself, and at "
    "the host's 0.5 ms the feedback is PID's.",
)
