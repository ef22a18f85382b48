"""What each vehicle's cooperative layer sees of the formation, per ``LinkParams.mode``.

'exchange': own state fresh, the other vehicles' and the load's through delayed, lossy
channels (:class:`slungload.model.link.FormationExchange`).
'uniform': the whole snapshot (own state included) ``delay`` late through one lossy channel
per vehicle: the delay then models local processing as well as communication, and every
view is a consistent snapshot of one instant.
"""
from __future__ import annotations

import numpy as np

from slungload.control.interfaces import FormationView
from slungload.model.link import DelayedLink, FormationExchange
from slungload.scenario.spec import LinkParams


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
        snap = (np.array(r_vehicles, float), np.array(v_vehicles, float),
                np.array(r_load, float), np.array(v_load, float))
        if not self._primed:
            for link in self.links:
                link.reset(self.rng, snap, t)
            self._primed = True
        out = []
        for link in self.links:
            link.send(t, snap)
            rv, vv, rl, vl = link.receive(t)
            out.append(FormationView(t=float(t), r_vehicles=rv.copy(), v_vehicles=vv.copy(),
                                     r_load=rl.copy(), v_load=vl.copy()))
        return out


def make_exchange(n_vehicles: int, params: LinkParams):
    """The link model named by ``params.mode``."""
    if params.mode == "uniform":
        return UniformDelay(n_vehicles, params)
    return FormationExchange(n_vehicles, params)
