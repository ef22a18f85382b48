"""Inter-agent link: fixed delay, random packet loss, hold-last-value receiver (Section 3.1).

The paper adds a fixed t_d = 0.04 s delay to what the agents exchange; the introduction also
names occasional packet loss. A packet sent at t_s is delivered at exactly t_s + delay, or is
lost with probability ``loss_probability`` (decided at sending, one uniform draw per packet
from the Generator given to ``reset``); the receiver always holds the most recent packet it
has been delivered.

:class:`FormationLink` builds, for the 100 Hz cooperative layer, each vehicle's
:class:`FormationView`, per ``link.mode`` and ``sensors.payload_source``:

- 'peers' (and its old name 'exchange'): own state fresh, every other vehicle's through its
  own channel (independent losses), and the load's either through one more channel per
  receiver (``payload_source = "link"``) or fresh, as the vehicle sensed it on board
  (``"onboard"``: Remark 1; the delay is for "communication issues between the agents");
- 'uniform': the whole snapshot (own state and the load's included, whatever its source)
  ``delay`` late through one lossy channel per vehicle: the delay then models local processing
  as well as communication, and every view is a consistent snapshot of one instant.

Channels are numbered in the order their packets are sent, which is the order of the loss
draws: 'peers' the vehicle channels j -> i in sorted (j, i) order (j != i), then (load over
the link) the load channel of each receiver i; 'uniform' the channel of each vehicle i. At the
first call every receiver is primed with that call's states (the formation is known at the
start), so the views are defined from t = 0.

One code for both engines: each channel is a ring buffer of (due time, send time, packet) in
the object's arrays (``consts`` LC_*, ``state``), and :func:`link_views` (compiled) sends
and receives on them; the Python object draws the loss uniforms and calls it, the compiled
loop (sim/fast_loops.py) calls it on the same object's arrays with the uniforms the object
draws in chunks (:meth:`FormationLink.loss_draws`, the same stream in the same order).

Times: delivery is due when ``t >= t_s + delay - TIME_TOL`` with TIME_TOL = 1e-9 s, so a
delay that is a whole number of controller periods is not lost to rounding of k * dt.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from slungload.control.interfaces import FormationView
from slungload.layout import offsets
from slungload.scenario.spec import LinkParams

TIME_TOL = 1e-9  # [s]
LK_PEERS, LK_UNIFORM, LK_PEERS_ONBOARD = 0, 1, 2  # link modes (LC_MODE)
# FormationLink.consts: mode (LK_*), delay [s], loss probability [-]
LINK_CONSTS = (("mode", 1), ("delay", 1), ("loss_probability", 1))
LC_MODE, LC_DELAY, LC_LOSS, LC_SIZE = offsets(*LINK_CONSTS)
RING_SLACK = 3  # ring slots beyond the packets a delay keeps in flight at the call period


def link_mode(params: LinkParams, payload_source: str) -> int:
    """LK_* of ``params.mode`` ('peers' = 'exchange', 'uniform') with the load's state over the
    link (``payload_source = "link"``) or sensed on board ("onboard")."""
    if params.mode == "uniform":
        return LK_UNIFORM
    return LK_PEERS if payload_source == "link" else LK_PEERS_ONBOARD


def channel_layout(mode: int, nv: int) -> tuple[int, int]:
    """(number of channels, floats per packet) of a link mode for nv vehicles."""
    if mode == LK_UNIFORM:
        return nv, 6 * nv + 6  # the snapshot [r_vehicles, v_vehicles, r_load row i, v_load row i]
    n_peer = nv * (nv - 1)
    return (n_peer + nv if mode == LK_PEERS else n_peer), 6  # [r, v]


# --------------------------------------------------------------------------- kernels
@njit(cache=True, inline="always")
def peer_channel(j, i, nv):
    """The channel carrying vehicle j's state to vehicle i (j != i): sorted (j, i) order."""
    return j * (nv - 1) + (i if i < j else i - 1)


@njit(cache=True, inline="always")
def _packet(mode, c, rv, vv, rl, vl, out):
    """Write channel c's packet of this cycle into ``out`` (channel_layout's width)."""
    nv = rv.shape[0]
    if mode == LK_UNIFORM:  # vehicle c's snapshot
        for j in range(nv):
            for k in range(3):
                out[3 * j + k] = rv[j, k]
                out[3 * nv + 3 * j + k] = vv[j, k]
        for k in range(3):
            out[6 * nv + k] = rl[c, k]
            out[6 * nv + 3 + k] = vl[c, k]
    elif c < nv * (nv - 1):  # a peer channel j -> i carries vehicle j's state
        j = c // (nv - 1)
        for k in range(3):
            out[k] = rv[j, k]
            out[3 + k] = vv[j, k]
    else:  # the load channel of receiver i: the load's state as given for vehicle i
        i = c - nv * (nv - 1)
        for k in range(3):
            out[k] = rl[i, k]
            out[3 + k] = vl[i, k]


@njit(cache=True, inline="always")
def _send(c, t, delay, lost, due, sent, head, count):
    """Queue a packet on channel c due at t + delay unless lost; returns its ring slot (the
    caller writes the packet into ``val[c, slot]``) or -1 when it is lost."""
    if lost:
        return -1
    cap = due.shape[1]
    if count[c] >= cap:
        raise RuntimeError("link ring buffer overflow: views() called more often than the period it was sized for")
    slot = head[c] + count[c]
    if slot >= cap:  # wrap without '%': numba's Python-semantics modulo made this 20x slower
        slot -= cap
    due[c, slot] = t + delay
    sent[c, slot] = t
    count[c] += 1
    return slot


@njit(cache=True, inline="always")
def _receive(c, t, due, sent, val, head, count, held, held_sent):
    """Pop every packet of channel c due by t; the latest one is held."""
    cap = due.shape[1]
    while count[c] > 0 and due[c, head[c]] <= t + TIME_TOL:
        h = head[c]
        held_sent[c] = sent[c, h]
        for k in range(held.shape[1]):
            held[c, k] = val[c, h, k]
        head[c] = 0 if h + 1 == cap else h + 1
        count[c] -= 1


@njit(cache=True, inline="always")
def link_is_ideal(consts):
    """Delay 0 and no loss: every packet arrives the instant it is sent (:func:`ideal_link_views`)."""
    return consts[LC_DELAY] == 0.0 and consts[LC_LOSS] == 0.0


@njit(cache=True, inline="always")
def ideal_link_views(rv, vv, rl, vl, view_r, view_v, view_rl, view_vl):
    """:func:`link_views` of an ideal link (:func:`link_is_ideal`; the point-mass loop's default):
    in every mode each view is the formation now, with its own load row, which is what the rings
    would deliver, without them (no rings, no draws)."""
    nv = rv.shape[0]
    for i in range(nv):
        for j in range(nv):
            for k in range(3):
                view_r[i, j, k] = rv[j, k]
                view_v[i, j, k] = vv[j, k]
        for k in range(3):
            view_rl[i, k] = rl[i, k]
            view_vl[i, k] = vl[i, k]


@njit(cache=True)
def link_views(t, consts, state, u_loss, rv, vv, rl, vl, view_r, view_v, view_rl, view_vl):
    """Send this cycle's states and fill each vehicle's view.

    consts : LC_*; state : (primed (1,), due, sent (n_ch, cap), val (n_ch, cap, width), head,
        count (n_ch,) int, held (n_ch, width), held_sent (n_ch,)), updated in place
    u_loss : (n_ch,)  this call's uniforms, in channel order (a packet is lost when u < p)
    rv, vv : (nv, 3)  what the vehicles send; rl, vl : (nv, 3)  row i: the load's state for
        vehicle i (sent over its load channel, on board its fresh measurement, in 'uniform'
        its snapshot's)
    view_r, view_v : (nv, nv, 3); view_rl, view_vl : (nv, 3)  out
    """
    primed, due, sent, val, head, count, held, held_sent = state
    mode = int(consts[LC_MODE])
    delay, loss_p = consts[LC_DELAY], consts[LC_LOSS]
    nv = rv.shape[0]
    n_ch = due.shape[0]
    if primed[0] == 0:
        for c in range(n_ch):
            head[c] = 0
            count[c] = 0
            held_sent[c] = t
            _packet(mode, c, rv, vv, rl, vl, held[c])
        primed[0] = 1
    for c in range(n_ch):  # channel order = the loss draws' order
        slot = _send(c, t, delay, u_loss[c] < loss_p, due, sent, head, count)
        if slot >= 0:
            _packet(mode, c, rv, vv, rl, vl, val[c, slot])
        _receive(c, t, due, sent, val, head, count, held, held_sent)
    for i in range(nv):
        if mode == LK_UNIFORM:  # the whole snapshot as held
            for j in range(nv):
                for k in range(3):
                    view_r[i, j, k] = held[i, 3 * j + k]
                    view_v[i, j, k] = held[i, 3 * nv + 3 * j + k]
            for k in range(3):
                view_rl[i, k] = held[i, 6 * nv + k]
                view_vl[i, k] = held[i, 6 * nv + 3 + k]
            continue
        for j in range(nv):  # own state fresh, the others' as held
            for k in range(3):
                if j == i:
                    view_r[i, j, k] = rv[j, k]
                    view_v[i, j, k] = vv[j, k]
                else:
                    c = peer_channel(j, i, nv)
                    view_r[i, j, k] = held[c, k]
                    view_v[i, j, k] = held[c, 3 + k]
        for k in range(3):  # the load's as held (over the link) or fresh (on board)
            if mode == LK_PEERS:
                c = nv * (nv - 1) + i
                view_rl[i, k] = held[c, k]
                view_vl[i, k] = held[c, 3 + k]
            else:
                view_rl[i, k] = rl[i, k]
                view_vl[i, k] = vl[i, k]


@njit(cache=True, inline="always")
def same_view(view_r, view_v, view_rl, view_vl, i, j):
    """True when vehicle i's view is exactly vehicle j's (an ideal link, or equal deliveries)."""
    for m in range(view_r.shape[1]):
        for k in range(3):
            if view_r[i, m, k] != view_r[j, m, k] or view_v[i, m, k] != view_v[j, m, k]:
                return False
    for k in range(3):
        if view_rl[i, k] != view_rl[j, k] or view_vl[i, k] != view_vl[j, k]:
            return False
    return True


# --------------------------------------------------------------------------- wrapper
class FormationLink:
    """Each vehicle's view of the formation through the link ``params`` describes.

    Parameters
    ----------
    n_vehicles : int
    params : LinkParams  (mode, delay, loss probability)
    payload_source : 'link' (the load's state over its own channels) or 'onboard' (given per
        vehicle, fresh in 'peers' mode)
    period : float  [s]  the interval between calls of :meth:`views` (the controller period);
        it sizes the rings (the packets a delay keeps in flight)
    """

    def __init__(self, n_vehicles: int, params: LinkParams, payload_source: str, period: float):
        if not period > 0:
            raise ValueError(f"period = {period!r}: must be > 0 s")
        self.nv = int(n_vehicles)
        self.params = params
        self.mode = link_mode(params, payload_source)
        self.consts = np.array([self.mode, params.delay, params.loss_probability], dtype=float)
        self.n_channels, width = channel_layout(self.mode, self.nv)
        cap = int(math.ceil(params.delay / period + 1e-9)) + RING_SLACK
        n = self.n_channels
        # primed, due, sent, val, head, count, held, held_sent (link_views)
        self.state = (np.zeros(1, dtype=np.int64), np.zeros((n, cap)), np.zeros((n, cap)), np.zeros((n, cap, width)),
                      np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64), np.zeros((n, width)), np.zeros(n))
        self.ideal = bool(link_is_ideal(self.consts))
        self.rng: np.random.Generator | None = None

    def reset(self, rng: np.random.Generator) -> None:
        """Empty the channels (they are primed at the next :meth:`views`); losses from ``rng``."""
        self.rng = rng
        self.state[0][0] = 0

    def loss_draws(self, n: int) -> np.ndarray:
        """(n, n_channels) the loss uniforms of the next n cycles, one per channel per cycle, in
        channel order. An ideal link never reads them and nothing else draws from its stream, so
        it draws none (shape (0, n_channels))."""
        if self.rng is None:
            raise RuntimeError("FormationLink.views before reset(rng)")
        if self.ideal:
            return np.zeros((0, self.n_channels))
        return self.rng.random((n, self.n_channels))

    @property
    def held_sent(self) -> np.ndarray:
        """(n_channels,) send time of each channel's held packet [s] (its age is t minus it)."""
        return self.state[7]

    def views(self, t: float, r_vehicles, v_vehicles, r_load, v_load) -> list[FormationView]:
        """Send this cycle's states and return one FormationView per vehicle.

        r_vehicles, v_vehicles : ndarray, shape (nv, 3)  what the vehicles send [m], [m/s]
        r_load, v_load : ndarray, shape (3,) or (nv, 3)  the load's state, one for all vehicles
            or one row per vehicle (row i: what vehicle i sends itself over its load channel,
            or, on board, what it sensed)
        """
        nv = self.nv
        rv = np.ascontiguousarray(r_vehicles, dtype=float)
        vv = np.ascontiguousarray(v_vehicles, dtype=float)
        # copies: a (nv, 3) load state would pass as broadcast_to's read-only view, which numba
        # compiles the link kernels for apart from the writable arrays of the other calls
        rl = np.broadcast_to(np.asarray(r_load, dtype=float), (nv, 3)).copy()
        vl = np.broadcast_to(np.asarray(v_load, dtype=float), (nv, 3)).copy()
        out = (np.empty((nv, nv, 3)), np.empty((nv, nv, 3)), np.empty((nv, 3)), np.empty((nv, 3)))
        u = self.loss_draws(1)
        if self.ideal:
            ideal_link_views(rv, vv, rl, vl, *out)
        else:
            link_views(float(t), self.consts, self.state, u[0], rv, vv, rl, vl, *out)
        view_r, view_v, view_rl, view_vl = out
        return [FormationView(t=float(t), r_vehicles=view_r[i], v_vehicles=view_v[i], r_load=view_rl[i],
                              v_load=view_vl[i]) for i in range(nv)]
