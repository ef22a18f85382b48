"""Inter-agent link: fixed delay, random packet loss, hold-last-value receiver (Section 3.1).

The paper adds a fixed t_d = 0.04 s delay to what the agents exchange; the introduction also
names occasional packet loss. A packet sent at t_s is delivered at exactly t_s + delay, or is
lost with probability ``loss_probability`` (decided at sending, one uniform draw per packet
from the Generator given to ``reset``); the receiver always holds the most recent packet it
has been delivered.

:class:`DelayedLink` is one directed channel carrying any value. :class:`FormationExchange`
builds, for the 100 Hz cooperative layer, each vehicle's :class:`FormationView` in
``link.mode = "peers"`` (and its old name "exchange"): its own state fresh, every other
vehicle's through its own channel (independent losses), and the load's either through one
more channel per receiver (``sensors.payload_source = "link"``) or fresh, as the vehicle
sensed it on board (``"onboard"``: Remark 1; the delay is for "communication issues between
the agents", Section 3.1). ``sim/views.py`` has the 'uniform' mode and picks the model.

Times: delivery is due when ``t >= t_s + delay - TIME_TOL`` with TIME_TOL = 1e-9 s, so a
delay that is a whole number of controller periods is not lost to rounding of k * dt.
"""
from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from slungload.control.interfaces import FormationView
from slungload.scenario.spec import LinkParams

TIME_TOL = 1e-9  # [s]


class DelayedLink:
    """One directed channel: send(t, value); receive(t) -> the latest delivered value."""

    def __init__(self, delay: float, loss_probability: float = 0.0):
        if not delay >= 0:
            raise ValueError(f"delay = {delay!r}: must be >= 0 s")
        if not 0 <= loss_probability < 1:
            raise ValueError(f"loss_probability = {loss_probability!r}: must lie in [0, 1)")
        self.delay = float(delay)
        self.loss_probability = float(loss_probability)
        self.rng: np.random.Generator | None = None
        self._queue: deque = deque()
        self.held: Any = None
        self.held_sent_at = -np.inf  # send time of the held value [s]
        self.sent = 0
        self.lost = 0

    @classmethod
    def from_params(cls, params: LinkParams) -> "DelayedLink":
        return cls(params.delay, params.loss_probability)

    def reset(self, rng: np.random.Generator, initial: Any = None, t0: float = -np.inf) -> None:
        """Empty the channel; the receiver holds ``initial`` (sent at t0) until a packet arrives."""
        self.rng = rng
        self._queue.clear()
        self.held = initial
        self.held_sent_at = t0
        self.sent = 0
        self.lost = 0

    def send(self, t: float, value: Any) -> bool:
        """Send ``value`` at time t; returns False if the packet is lost."""
        if self.rng is None:
            raise RuntimeError("DelayedLink.send before reset(rng)")
        self.sent += 1
        if self.rng.random() < self.loss_probability:
            self.lost += 1
            return False
        self._queue.append((t + self.delay, t, value))
        return True

    def receive(self, t: float) -> Any:
        """The most recent value delivered by time t (held across losses); None if none yet."""
        while self._queue and self._queue[0][0] <= t + TIME_TOL:
            _, self.held_sent_at, self.held = self._queue.popleft()
        return self.held

    def age(self, t: float) -> float:
        """How old the held value is at time t [s] (delay, or more after losses)."""
        return t - self.held_sent_at


class FormationExchange:
    """Each vehicle's view of the formation: own state fresh, the peers' through delayed, lossy links.

    Channels: for every ordered pair (j -> i), j != i, vehicle j's (r_j, v_j); with
    ``payload_over_link`` also load -> i, the load's (r_l, v_l) (``payload_source = "link"``).
    Without it the load's state in view i is the one given for vehicle i this cycle, fresh
    (``payload_source = "onboard"``). Packets are sent, and their loss draws made, in the order
    vehicle channels by sorted (j, i), then the load channels by receiver. At the first call
    every receiver is primed with that call's states (the formation is known at the start), so
    the views are defined from t = 0.
    """

    def __init__(self, n_vehicles: int, params: LinkParams, payload_over_link: bool = True):
        self.nv = int(n_vehicles)
        self.params = params
        self.payload_over_link = bool(payload_over_link)
        self.vehicle_links = {(j, i): DelayedLink.from_params(params)
                              for i in range(self.nv) for j in range(self.nv) if j != i}
        self.load_links = [DelayedLink.from_params(params) for _ in range(self.nv)] if payload_over_link else []
        self.rng: np.random.Generator | None = None
        self._primed = False

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self._primed = False

    def views(self, t: float, r_vehicles, v_vehicles, r_load, v_load) -> list[FormationView]:
        """Send this cycle's states and return one FormationView per vehicle.

        r_vehicles, v_vehicles : ndarray, shape (nv, 3)  true (or measured) states [m], [m/s]
        r_load, v_load : ndarray, shape (3,) or (nv, 3)  the load's state, one for all vehicles
            or one row per vehicle (row i: what vehicle i sends itself over its load channel,
            or, on board, what it sensed)
        """
        if self.rng is None:
            raise RuntimeError("FormationExchange.views before reset(rng)")
        rv = np.array(r_vehicles, dtype=float)
        vv = np.array(v_vehicles, dtype=float)
        rl_in = np.broadcast_to(np.asarray(r_load, dtype=float), (self.nv, 3))
        vl_in = np.broadcast_to(np.asarray(v_load, dtype=float), (self.nv, 3))
        if not self._primed:
            for (j, _i), link in self.vehicle_links.items():
                link.reset(self.rng, (rv[j].copy(), vv[j].copy()), t)
            for i, link in enumerate(self.load_links):
                link.reset(self.rng, (rl_in[i].copy(), vl_in[i].copy()), t)
            self._primed = True
        # fixed channel order so the loss draws are reproducible
        for (j, i) in sorted(self.vehicle_links):
            self.vehicle_links[(j, i)].send(t, (rv[j].copy(), vv[j].copy()))
        for i, link in enumerate(self.load_links):
            link.send(t, (rl_in[i].copy(), vl_in[i].copy()))
        out = []
        for i in range(self.nv):
            r_i = rv.copy()
            v_i = vv.copy()
            for j in range(self.nv):
                if j != i:
                    r_i[j], v_i[j] = self.vehicle_links[(j, i)].receive(t)
            if self.payload_over_link:
                rl, vl = self.load_links[i].receive(t)
            else:
                rl, vl = rl_in[i], vl_in[i]
            out.append(FormationView(t=float(t), r_vehicles=r_i, v_vehicles=v_i, r_load=rl.copy(), v_load=vl.copy()))
        return out
