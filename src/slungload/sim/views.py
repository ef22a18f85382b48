"""What each vehicle's cooperative layer sees of the formation, per ``link.mode`` and
``sensors.payload_source``.

'peers' (and its old name 'exchange'): own state fresh, the other vehicles' through delayed,
lossy channels, the load's through one more channel per receiver ('link') or fresh as the
vehicle sensed it ('onboard') (:class:`slungload.model.link.FormationExchange`).
'uniform': the whole snapshot (own state and the load's included, whatever its source)
``delay`` late through one lossy channel per vehicle: the delay then models local processing
as well as communication, and every view is a consistent snapshot of one instant.

The loops hand :meth:`views` the load's state either once (shape (3,), the true state sent
over the link) or per vehicle (shape (nv, 3), what each vehicle sensed on board).
"""
from __future__ import annotations

import numpy as np

from slungload.control.interfaces import FormationView
from slungload.model.link import DelayedLink, FormationExchange
from slungload.model.sensors import PayloadSensor
from slungload.scenario.spec import LinkParams, Scenario


class UniformDelay:
    """Each vehicle receives the whole formation snapshot ``delay`` late (lossy, hold last)."""

    def __init__(self, n_vehicles: int, params: LinkParams):
        self.nv = int(n_vehicles)
        self.links = [DelayedLink.from_params(params) for _ in range(self.nv)]
        self.rng = None
        self._primed = False

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self._primed = False

    def views(self, t, r_vehicles, v_vehicles, r_load, v_load) -> list[FormationView]:
        """r_load, v_load : shape (3,) or (nv, 3) (row i: the load's state in vehicle i's snapshot)."""
        rv, vv = np.array(r_vehicles, float), np.array(v_vehicles, float)
        rl_in = np.broadcast_to(np.asarray(r_load, dtype=float), (self.nv, 3))
        vl_in = np.broadcast_to(np.asarray(v_load, dtype=float), (self.nv, 3))
        snaps = [(rv, vv, rl_in[i].copy(), vl_in[i].copy()) for i in range(self.nv)]
        if not self._primed:
            for link, snap in zip(self.links, snaps):
                link.reset(self.rng, snap, t)
            self._primed = True
        out = []
        for link, snap in zip(self.links, snaps):
            link.send(t, snap)
            rv_i, vv_i, rl, vl = link.receive(t)
            out.append(FormationView(t=float(t), r_vehicles=rv_i.copy(), v_vehicles=vv_i.copy(),
                                     r_load=rl.copy(), v_load=vl.copy()))
        return out


def make_exchange(n_vehicles: int, params: LinkParams, payload_source: str = "link"):
    """The link model named by ``params.mode`` ('peers' = 'exchange', 'uniform'), with the load's
    state over the link (``payload_source = "link"``) or sensed on board ("onboard")."""
    if params.mode == "uniform":
        return UniformDelay(n_vehicles, params)
    return FormationExchange(n_vehicles, params, payload_over_link=(payload_source == "link"))


def make_payload_sensors(sc: Scenario, seeds) -> list[PayloadSensor] | None:
    """Each vehicle's on-board load sensor, reset on its own stream (one SeedSequence per
    vehicle), when ``sensors.payload_source = "onboard"``; None when the load's state is sent
    over the link. Shared by both reference loops."""
    if sc.sensors.payload_source != "onboard":
        return None
    out = [PayloadSensor(sc.sensors) for _ in range(sc.n_vehicles)]
    for s, seed in zip(out, seeds):
        s.reset(np.random.default_rng(seed))
    return out


def load_inputs(load_sensors, r_load, v_load):
    """What the views are given of the load this cycle: the true state (3,) to send over the link,
    or each vehicle's on-board measurement (nv, 3), drawn vehicle by vehicle."""
    if load_sensors is None:
        return r_load, v_load
    m = [s.measure(r_load, v_load) for s in load_sensors]
    return np.array([a for a, _ in m]), np.array([b for _, b in m])
