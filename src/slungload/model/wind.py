"""Wind disturbances: constant wind, Dryden turbulence (MIL-F-8785C low altitude), 1-cosine gust.

None of these is in the paper's test cases (``wind.kind = "none"`` in tc1/tc2); they are the
"beyond the paper" disturbances of hifi-model.md. :class:`WindField` is what the sim loop
uses: ``reset(rng)`` at the start of a run, then ``sample(t, positions, velocities, dt)`` once
per plant step; the returned wind is held over the step (zero-order hold).

Dryden turbulence (low altitude, h in feet, 10 ft <= h <= 1000 ft)
------------------------------------------------------------------
    L_w = h,  L_u = L_v = h / (0.177 + 0.000823 h)^1.2
    sigma_w = 0.1 W20,  sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4
    W20 = 15 / 30 / 45 kt (light / moderate / severe), the wind speed at 20 ft.
    H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u/V) s)
    H_v,w(s) = sigma sqrt(L / (pi V)) (1 + sqrt(3) (L/V) s) / (1 + (L/V) s)^2
driven by white noise of unit one-sided PSD, so that each output has variance sigma^2.

Discretisation. Under Taylor's frozen-turbulence hypothesis the filters are fixed in space:
written in the travelled distance xi = V t their spatial spectra depend on L only, and a time
step dt is a distance step h = V dt. Each channel is advanced by the *exact* discretisation of
its shaping filter over h (state transition and process-noise covariance in closed form), so
the output variance and correlation length are right for any step and any (slowly varying)
airspeed:
- u: n_{k+1} = a n_k + sqrt(1 - a^2) eta_k, a = exp(-h/L_u), output sigma_u n (unit-variance n);
- v, w: the cascade x1' = -x1/L + white, x2' = -x2/L + x1 (per unit distance, noise intensity
  pi), output sigma sqrt(L/pi)/L^2 (sqrt(3) L x1 + (1 - sqrt(3)) x2).
The first sample draws the states from their stationary distribution (no start-up transient).

Airspeed floor. Frozen turbulence needs the airspeed to be large compared with the gust
velocities; near hover it is not, and V -> 0 would freeze the turbulence in time. The filters
use V = max(|v_air|, airspeed_floor) (WindParams.airspeed_floor, 5 m/s by default): near hover
the turbulence then evolves as if the formation crossed the frozen field at the floor speed.

Axes. u lies along the horizontal direction of the mean wind (north when there is no mean
wind), v horizontal and 90 deg to its right, w down (NED), as in the low-altitude form of
MIL-F-8785C where the turbulence axes follow the mean wind.

Space. One realisation is applied to every body (the field is sampled at the bodies' mean
position and mean velocity). The formation spans |a| = 10 m, small against L_u (23-300 m)
but not against L_w = h at low altitude: differential vertical gusts between the vehicles are
therefore underestimated.

1-cosine gust
-------------
    v(x) = (V_m / 2)(1 - cos(pi x / d_m)),  x = distance travelled since gust_start
           (the integral of the floored airspeed V).
gust_shape "bump": the full 1-cosine over 0 <= x <= 2 d_m (the gust passes, zero after);
gust_shape "ramp": MIL-F-8785C's discrete gust, rising over 0 <= x <= d_m and holding V_m.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from slungload.scenario.spec import WindParams

FT = 0.3048  # [m] per foot
KT = 1852.0 / 3600.0  # [m/s] per knot
W20_KT = {"light": 15.0, "moderate": 30.0, "severe": 45.0}  # MIL-F-8785C / MIL-HDBK-1797
H_MIN_FT, H_MAX_FT = 10.0, 1000.0  # validity of the low-altitude model
SQRT3 = math.sqrt(3.0)


def dryden_scales(h_m: float, intensity: str) -> tuple[float, float, float, float]:
    """(sigma_u = sigma_v, sigma_w [m/s], L_u = L_v, L_w [m]) at altitude h_m above ground [m].

    h is clipped to the model's 10-1000 ft range.
    """
    if intensity not in W20_KT:
        raise ValueError(f"turbulence = {intensity!r}: must be one of {sorted(W20_KT)}")
    h = min(max(h_m / FT, H_MIN_FT), H_MAX_FT)  # [ft]
    base = 0.177 + 0.000823 * h
    sigma_w = 0.1 * W20_KT[intensity] * KT
    sigma_uv = sigma_w / base**0.4
    L_w = h * FT
    L_uv = h / base**1.2 * FT
    return sigma_uv, sigma_w, L_uv, L_w


# --------------------------------------------------------------------------- exact discretisation
@njit(cache=True)
def _f1(x):
    """1 - e^-x (1 + x), accurate for small x (series below 0.1)."""
    if x < 0.1:
        s, term = 0.0, x  # term = x^n / n!
        for n in range(2, 16):
            term *= x / n
            s += (-1.0) ** n * (n - 1) * term
        return s
    return -math.expm1(-x) - x * math.exp(-x)


@njit(cache=True)
def _f2(x):
    """2 - e^-x (x^2 + 2x + 2), accurate for small x (series below 0.1)."""
    if x < 0.1:
        s, term = 0.0, x * x / 2.0  # term = x^n / n!
        for n in range(3, 18):
            term *= x / n
            s -= (-1.0) ** n * (n - 1) * (n - 2) * term
        return s
    return 2.0 - math.exp(-x) * (x * x + 2.0 * x + 2.0)


@njit(cache=True)
def transverse_step_matrices(h, L):
    """Exact discretisation over a distance step h of the v/w cascade with length scale L.

    Returns (phi11, phi21, phi22, l11, l21, l22): x_{k+1} = Phi x_k + chol(Q_d) eta with
    Phi = e^{-h/L} [[1, 0], [h, 1]] and Q_d = pi int_0^h e^{-2s/L} [[1, s], [s, s^2]] ds.
    """
    e = math.exp(-h / L)
    k = 2.0 / L
    x = k * h
    i0 = -math.expm1(-x) / k
    i1 = _f1(x) / (k * k)
    i2 = _f2(x) / (k * k * k)
    l11 = math.sqrt(math.pi * i0)
    l21 = math.pi * i1 / l11
    l22 = math.sqrt(max(math.pi * i2 - l21 * l21, 0.0))
    return e, e * h, e, l11, l21, l22


@njit(cache=True)
def transverse_output_gain(L):
    """Gains (g1, g2) of y = sigma (g1 x1 + g2 x2) for the v/w cascade."""
    c = math.sqrt(L / math.pi) / (L * L)
    return c * SQRT3 * L, c * (1.0 - SQRT3)


@njit(cache=True)
def dryden_advance(state, h, L_u, L_v, L_w, eta):
    """Advance the normalised Dryden state by a distance step h (in place).

    state : ndarray, shape (5,)  [n_u, x1_v, x2_v, x1_w, x2_w]
    eta : ndarray, shape (5,)  independent standard normal draws
    Returns the unit-sigma outputs (u/sigma_u, v/sigma_v, w/sigma_w).
    """
    a = math.exp(-h / L_u)
    state[0] = a * state[0] + math.sqrt(max(1.0 - a * a, 0.0)) * eta[0]
    out_v = 0.0
    out_w = 0.0
    for ch in range(2):
        L = L_v if ch == 0 else L_w
        o = 1 + 2 * ch
        p11, p21, p22, l11, l21, l22 = transverse_step_matrices(h, L)
        x1, x2 = state[o], state[o + 1]
        state[o] = p11 * x1 + l11 * eta[o]
        state[o + 1] = p21 * x1 + p22 * x2 + l21 * eta[o] + l22 * eta[o + 1]
        g1, g2 = transverse_output_gain(L)
        y = g1 * state[o] + g2 * state[o + 1]
        if ch == 0:
            out_v = y
        else:
            out_w = y
    return state[0], out_v, out_w


@njit(cache=True)
def dryden_sequence(n, h, L_u, L_v, L_w, eta, state):
    """n unit-sigma samples (n, 3) at a constant distance step h (for analysis and tests)."""
    out = np.empty((n, 3))
    for k in range(n):
        out[k, 0], out[k, 1], out[k, 2] = dryden_advance(state, h, L_u, L_v, L_w, eta[k])
    return out


def stationary_state(L_w: float, L_v: float, rng: np.random.Generator) -> np.ndarray:
    """A draw of the normalised Dryden state from its stationary distribution."""
    state = np.empty(5)
    eta = rng.standard_normal(5)
    state[0] = eta[0]
    for ch, L in enumerate((L_v, L_w)):
        # stationary covariance of the cascade, intensity pi: pi [[L/2, L^2/4], [L^2/4, L^3/4]]
        P = math.pi * np.array([[L / 2.0, L * L / 4.0], [L * L / 4.0, L**3 / 4.0]])
        Lc = np.linalg.cholesky(P)
        state[1 + 2 * ch:3 + 2 * ch] = Lc @ eta[1 + 2 * ch:3 + 2 * ch]
    return state


def transverse_step_matrices_reference(h: float, L: float):
    """Van Loan's method with scipy's expm: (Phi (2,2), Q_d (2,2)) of the v/w cascade."""
    from scipy.linalg import expm

    A = np.array([[-1.0 / L, 0.0], [1.0, -1.0 / L]])
    Qc = np.array([[math.pi, 0.0], [0.0, 0.0]])
    M = np.block([[-A, Qc], [np.zeros((2, 2)), A.T]]) * h
    E = expm(M)
    Phi = E[2:, 2:].T
    Qd = Phi @ E[:2, 2:]
    return Phi, Qd


def gust_profile(x, amplitude, length: float, shape: str = "bump"):
    """1-cosine gust velocity at penetration distance x [m] (scalar or array), amplitude V_m."""
    x = np.asarray(x, dtype=float)
    amp = np.asarray(amplitude, dtype=float)
    if shape == "bump":
        inside = (x >= 0) & (x <= 2.0 * length)
        s = np.where(inside, 0.5 * (1.0 - np.cos(np.pi * x / length)), 0.0)
    elif shape == "ramp":
        s = np.where(x < 0, 0.0, np.where(x <= length, 0.5 * (1.0 - np.cos(np.pi * x / length)), 1.0))
    else:
        raise ValueError(f"gust_shape = {shape!r}: must be 'bump' or 'ramp'")
    return s[..., None] * amp if amp.ndim else s * amp


# --------------------------------------------------------------------------- the field
class WindField:
    """Wind at the bodies of a formation, NED [m/s], per WindParams.

    Parameters
    ----------
    params : WindParams
    field_elevation : float  [m]  unused by the low-altitude Dryden form (altitude above ground
        is -z_NED); kept so a terrain model can be added without changing callers
    """

    def __init__(self, params: WindParams, field_elevation: float = 0.0):
        self.params = params
        self.field_elevation = field_elevation
        kind = params.kind
        self.has_mean = kind in ("constant", "dryden+constant")
        self.has_turbulence = kind in ("dryden", "dryden+constant")
        self.has_gust = kind == "gust"
        self.mean = np.asarray(params.mean_ned, float) if self.has_mean else np.zeros(3)
        horiz = np.hypot(self.mean[0], self.mean[1])
        psi = math.atan2(self.mean[1], self.mean[0]) if horiz > 1e-6 else 0.0
        # columns: u (along the mean wind), v (90 deg right of it), w (down), in NED
        self.axes = np.array([[math.cos(psi), -math.sin(psi), 0.0],
                              [math.sin(psi), math.cos(psi), 0.0],
                              [0.0, 0.0, 1.0]])
        self.rng: np.random.Generator | None = None
        self._state: np.ndarray | None = None
        self._gust_x = 0.0
        self.last_turbulence = np.zeros(3)  # (u, v, w) of the last sample [m/s]

    def reset(self, rng: np.random.Generator) -> None:
        """Start a new realisation from ``rng`` (the only source of randomness)."""
        self.rng = rng
        self._state = None
        self._gust_x = 0.0
        self.last_turbulence = np.zeros(3)

    def sample(self, t: float, positions, velocities, dt: float) -> np.ndarray:
        """Wind at each body at time t, NED [m/s], shape (nb, 3).

        positions, velocities : ndarray, shape (nb, 3)  NED [m], [m/s] of the bodies
        dt : float  [s]  time since the previous sample (the filters advance by V dt)
        """
        pos = np.atleast_2d(np.asarray(positions, float))
        nb = pos.shape[0]
        wind = np.tile(self.mean, (nb, 1))
        if not (self.has_turbulence or self.has_gust):
            return wind
        if self.rng is None:
            raise RuntimeError("WindField.sample before reset(rng)")
        vel = np.atleast_2d(np.asarray(velocities, float))
        V = max(float(np.linalg.norm(vel.mean(axis=0) - self.mean)), self.params.airspeed_floor)
        if self.has_turbulence:
            h_agl = -float(pos[:, 2].mean())
            s_uv, s_w, L_uv, L_w = dryden_scales(h_agl, self.params.turbulence)
            if self._state is None:
                self._state = stationary_state(L_w, L_uv, self.rng)
                n_u, n_v, n_w = self._state[0], *self._unit_outputs(L_uv, L_w)
            else:
                n_u, n_v, n_w = dryden_advance(self._state, V * dt, L_uv, L_uv, L_w, self.rng.standard_normal(5))
            turb = np.array([s_uv * n_u, s_uv * n_v, s_w * n_w])
            self.last_turbulence = turb
            wind += self.axes @ turb
        if self.has_gust and t >= self.params.gust_start:
            self._gust_x += V * max(0.0, min(dt, t - self.params.gust_start))
            g = gust_profile(self._gust_x, self.params.gust_amplitude_ned, self.params.gust_length,
                             self.params.gust_shape)
            wind += g
        return wind

    def _unit_outputs(self, L_v: float, L_w: float):
        out = []
        for o, L in ((1, L_v), (3, L_w)):
            g1, g2 = transverse_output_gain(L)
            out.append(g1 * self._state[o] + g2 * self._state[o + 1])
        return out
