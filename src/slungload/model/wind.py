"""Wind disturbances: constant wind, Dryden turbulence (MIL-F-8785C low altitude), 1-cosine gust.

None of these is in the paper's test cases (``wind.kind = "none"`` in tc1/tc2); they are the
"beyond the paper" disturbances of hifi-model.md. :class:`WindField` is what the sim loop
uses: ``reset(rng)`` at the start of a run, then ``sample(t, positions, velocities, dt)`` once
per plant step; the returned wind is held over the step (zero-order hold). The field is its
arrays (``consts``, ``state``) and one compiled kernel, :func:`wind_sample_into`, which
``sample`` calls and the compiled loop (sim/fast_loops.py) calls in every step.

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
    return dryden_scales_kernel(float(h_m), W20_KT[intensity])


@njit(cache=True)
def dryden_scales_kernel(h_m, w20_kt):
    """:func:`dryden_scales` with the intensity as W20 [kt]."""
    h = min(max(h_m / FT, H_MIN_FT), H_MAX_FT)  # [ft]
    base = 0.177 + 0.000823 * h
    sigma_w = 0.1 * w20_kt * KT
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
    stationary_state_into(L_w, L_v, rng.standard_normal(5), state)
    return state


@njit(cache=True)
def stationary_state_into(L_w, L_v, eta, state):
    """The normalised Dryden state (5,) from 5 standard normals eta, stationary distribution.

    The cascade's stationary covariance (intensity pi) is pi [[L/2, L^2/4], [L^2/4, L^3/4]];
    its Cholesky factor in closed form: l11 = sqrt(P11), l21 = P21 / l11, l22 = sqrt(P22 - l21^2).
    """
    state[0] = eta[0]
    for ch in range(2):
        L = L_v if ch == 0 else L_w
        o = 1 + 2 * ch
        p11 = math.pi * (L / 2.0)
        p21 = math.pi * (L * L / 4.0)
        p22 = math.pi * (L * L * L / 4.0)
        l11 = math.sqrt(p11)
        l21 = p21 / l11
        l22 = math.sqrt(p22 - l21 * l21)
        state[o] = l11 * eta[o]
        state[o + 1] = l21 * eta[o] + l22 * eta[o + 1]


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


GUST_SHAPES = {"bump": 0, "ramp": 1}


@njit(cache=True)
def gust_factor(x, length, shape):
    """The 1-cosine profile's fraction of V_m at penetration distance x [m]; shape 0 bump, 1 ramp."""
    if shape == 0:
        if x >= 0.0 and x <= 2.0 * length:
            return 0.5 * (1.0 - math.cos(math.pi * x / length))
        return 0.0
    if x < 0.0:
        return 0.0
    if x <= length:
        return 0.5 * (1.0 - math.cos(math.pi * x / length))
    return 1.0


def gust_profile(x, amplitude, length: float, shape: str = "bump"):
    """1-cosine gust velocity at penetration distance x [m] (scalar or array), amplitude V_m."""
    if shape not in GUST_SHAPES:
        raise ValueError(f"gust_shape = {shape!r}: must be 'bump' or 'ramp'")
    x = np.asarray(x, dtype=float)
    amp = np.asarray(amplitude, dtype=float)
    code = GUST_SHAPES[shape]
    s = np.array([gust_factor(float(xi), float(length), code) for xi in x.reshape(-1)]).reshape(x.shape)
    return s[..., None] * amp if amp.ndim else s * amp


# --------------------------------------------------------------------------- the field
# WindField.consts: flags, mean wind (3), turbulence axes (3x3, row-major, columns u v w in NED),
# airspeed floor, W20 [kt], gust start [s], length d_m [m], amplitude V_m (3), shape (GUST_SHAPES)
WC_MEAN_ON, WC_TURB_ON, WC_GUST_ON, WC_MEAN, WC_AXES, WC_FLOOR, WC_W20 = 0, 1, 2, 3, 6, 15, 16
WC_GUST_START, WC_GUST_LENGTH, WC_GUST_AMP, WC_GUST_SHAPE, WC_SIZE = 17, 18, 19, 22, 23
# WindField.state: primed (the first turbulence sample drawn), the normalised Dryden state (5),
# the gust's penetration distance [m], the last turbulence (u, v, w) [m/s]
WS_PRIMED, WS_DRYDEN, WS_GUST_X, WS_TURB, WS_SIZE = 0, 1, 6, 7, 10
N_WIND_DRAWS = 5  # standard normals per sample with turbulence (the first: the stationary state)


@njit(cache=True)
def wind_sample_into(t, pos, vel, dt, c, s, eta, out):
    """WindField.sample: the wind at each body at time t, NED [m/s], into out (nb, 3).

    pos, vel : (nb, 3) the bodies' positions and velocities; dt : time since the previous
    sample; c : WC_*; s : WS_* (updated in place); eta : (N_WIND_DRAWS,) standard normals,
    read only with turbulence on.
    """
    nb = pos.shape[0]
    for b in range(nb):
        for j in range(3):
            out[b, j] = c[WC_MEAN + j]
    turb_on = c[WC_TURB_ON] > 0.5
    gust_on = c[WC_GUST_ON] > 0.5
    if not (turb_on or gust_on):
        return
    # airspeed of the mean body velocity, floored (module docstring)
    sq = 0.0
    for j in range(3):
        vm = 0.0
        for b in range(nb):
            vm += vel[b, j]
        d = vm / nb - c[WC_MEAN + j]
        sq += d * d
    V = max(math.sqrt(sq), c[WC_FLOOR])
    if turb_on:
        z = 0.0
        for b in range(nb):
            z += pos[b, 2]
        s_uv, s_w, L_uv, L_w = dryden_scales_kernel(-(z / nb), c[WC_W20])
        st = s[WS_DRYDEN:WS_DRYDEN + 5]
        if s[WS_PRIMED] < 0.5:  # the first sample: the stationary distribution
            stationary_state_into(L_w, L_uv, eta, st)
            s[WS_PRIMED] = 1.0
            n_u = st[0]
            g1, g2 = transverse_output_gain(L_uv)
            n_v = g1 * st[1] + g2 * st[2]
            g1, g2 = transverse_output_gain(L_w)
            n_w = g1 * st[3] + g2 * st[4]
        else:
            n_u, n_v, n_w = dryden_advance(st, V * dt, L_uv, L_uv, L_w, eta)
        s[WS_TURB] = s_uv * n_u
        s[WS_TURB + 1] = s_uv * n_v
        s[WS_TURB + 2] = s_w * n_w
        for j in range(3):
            a = c[WC_AXES + 3 * j]
            g = a * s[WS_TURB] + c[WC_AXES + 3 * j + 1] * s[WS_TURB + 1] + c[WC_AXES + 3 * j + 2] * s[WS_TURB + 2]
            for b in range(nb):
                out[b, j] += g
    t0 = c[WC_GUST_START]
    if gust_on and t >= t0:
        s[WS_GUST_X] += V * max(0.0, min(dt, t - t0))
        f = gust_factor(s[WS_GUST_X], c[WC_GUST_LENGTH], int(c[WC_GUST_SHAPE]))
        for b in range(nb):
            for j in range(3):
                out[b, j] += f * c[WC_GUST_AMP + j]


class WindField:
    """Wind at the bodies of a formation, NED [m/s], per WindParams.

    The field is its arrays (``consts`` WC_*, ``state`` WS_*) and :func:`wind_sample_into`
    (compiled), which both loops call: this object draws the turbulence's normals one sample at
    a time (:meth:`sample`), the compiled loop a chunk at a time (:meth:`noise`), the same
    stream in the same order.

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
        c = np.zeros(WC_SIZE)
        c[WC_MEAN_ON], c[WC_TURB_ON], c[WC_GUST_ON] = self.has_mean, self.has_turbulence, self.has_gust
        c[WC_MEAN:WC_MEAN + 3] = self.mean
        c[WC_AXES:WC_AXES + 9] = self.axes.reshape(-1)
        c[WC_FLOOR] = params.airspeed_floor
        if self.has_turbulence:
            if params.turbulence not in W20_KT:
                raise ValueError(f"turbulence = {params.turbulence!r}: must be one of {sorted(W20_KT)}")
            c[WC_W20] = W20_KT[params.turbulence]
        if self.has_gust:
            if params.gust_shape not in GUST_SHAPES:
                raise ValueError(f"gust_shape = {params.gust_shape!r}: must be 'bump' or 'ramp'")
            c[WC_GUST_START], c[WC_GUST_LENGTH] = params.gust_start, params.gust_length
            c[WC_GUST_AMP:WC_GUST_AMP + 3] = np.asarray(params.gust_amplitude_ned, float)
            c[WC_GUST_SHAPE] = GUST_SHAPES[params.gust_shape]
        self.consts = c
        self.state = np.zeros(WS_SIZE)
        self.rng: np.random.Generator | None = None
        self._no_draws = np.zeros(N_WIND_DRAWS)

    @property
    def last_turbulence(self) -> np.ndarray:
        """(u, v, w) of the last sample [m/s]."""
        return self.state[WS_TURB:WS_TURB + 3].copy()

    def reset(self, rng: np.random.Generator) -> None:
        """Start a new realisation from ``rng`` (the only source of randomness)."""
        self.rng = rng
        self.state[:] = 0.0

    def noise(self, n: int) -> np.ndarray:
        """The standard normals of the next n samples, (n, N_WIND_DRAWS); zeros (nothing drawn)
        without turbulence."""
        if not self.has_turbulence:
            return np.zeros((n, N_WIND_DRAWS))
        if self.rng is None:
            raise RuntimeError("WindField.noise before reset(rng)")
        return self.rng.standard_normal((n, N_WIND_DRAWS))

    def sample(self, t: float, positions, velocities, dt: float) -> np.ndarray:
        """Wind at each body at time t, NED [m/s], shape (nb, 3).

        positions, velocities : ndarray, shape (nb, 3)  NED [m], [m/s] of the bodies
        dt : float  [s]  time since the previous sample (the filters advance by V dt)
        """
        pos = np.ascontiguousarray(np.atleast_2d(np.asarray(positions, float)))
        vel = np.ascontiguousarray(np.broadcast_to(np.atleast_2d(np.asarray(velocities, float)), pos.shape))
        if (self.has_turbulence or self.has_gust) and self.rng is None:
            raise RuntimeError("WindField.sample before reset(rng)")
        eta = self.noise(1)[0] if self.has_turbulence else self._no_draws
        out = np.empty((pos.shape[0], 3))
        wind_sample_into(float(t), pos, vel, float(dt), self.consts, self.state, eta, out)
        return out
