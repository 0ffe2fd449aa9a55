"""How the silo is filled: gravity ramped over a whole fill, or the fill placed in flat layers.

`[silo] filling = "gravity_ramp"`: the whole fill is meshed at t = 0, stress-free, and gravity grows from 0 to g
over `[silo] fill_time`; the gate opens at `[silo] outlet_open_time`.

`[silo] filling = "layers"`: the fill arrives in `[silo] fill_layers` flat layers of height H/n at `[silo]
fill_rate` (m³/s of the whole silo: the full revolution, or per metre of slot length in plane strain), under full
gravity. The first layer is the mesh at t = 0; layer k (k = 1 … n − 1) is placed at t_k = k V/Q, V the volume of
one layer, on the fill's free surface up to the height (k + 1) H/n (`PfemDomain.add_layer`); filling ends at
t_n = n V/Q, when the last layer's material would have arrived at the rate; the gate opens at t_n + `[silo]
outlet_open_time`. Each layer settles the ones below against the wall, so the wall friction is mobilised as in
a silo filled from the top. The marker lines are the layers' mid-heights H (k − ½)/n, each seeded in its layer
as it is placed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The event name of layer k's placement.
LAYER_EVENT = "layer {}"


@dataclass(frozen=True)
class Filling:
    """The filling schedule of a silo case (times s, heights m, gravity m/s²).

    Attributes:
        layers: number of layers (1 for the gravity ramp: the whole fill at once).
        layer_interval: time between two layers' placements, s (0 for the gravity ramp).
        ramp_time: gravity ramps from 0 to g over this time, s (0 with layers).
        fill_height: H, the height the fill is placed to.
        opening_time: when the gate opens, s (absolute).
        gravity: g.
    """

    layers: int
    layer_interval: float
    ramp_time: float
    fill_height: float
    opening_time: float
    gravity: float

    @classmethod
    def of(cls, case) -> "Filling":
        silo = case.silo
        if silo.filling == "gravity_ramp":
            return cls(1, 0.0, silo.fill_time, silo.fill_height, silo.outlet_open_time, case.gravity)
        layers = silo.fill_layers
        section = 0.25 * np.pi * silo.diameter ** 2 if case.model == "axisymmetric" else silo.diameter
        interval = section * silo.fill_height / layers / silo.fill_rate
        return cls(layers, interval, 0.0, silo.fill_height, layers * interval + silo.outlet_open_time, case.gravity)

    @property
    def layer_height(self) -> float:
        """Height of one layer as placed, m."""
        return self.fill_height / self.layers

    @property
    def filling_end(self) -> float:
        """When the filling is over, s: the gravity ramp's end, or when the last layer's material has arrived."""
        return self.layers * self.layer_interval if self.layers > 1 else self.ramp_time

    def gravity_at(self, t: float) -> float:
        """Gravity at time `t`, m/s²: ramped from 0 to g over the ramp time, else g."""
        if self.ramp_time > 0.0:
            return self.gravity * min(1.0, t / self.ramp_time)
        return self.gravity

    def layer_placements(self) -> list[tuple[str, float]]:
        """(event name, time s) of the placements of layers 1 … n − 1 (none for the gravity ramp)."""
        return [(LAYER_EVENT.format(k), k * self.layer_interval) for k in range(1, self.layers)]

    def layer_of(self, event_name: str) -> int | None:
        """The layer the event `event_name` places, or None for another event."""
        for k in range(1, self.layers):
            if event_name == LAYER_EVENT.format(k):
                return k
        return None

    def layer_top(self, layer: int) -> float:
        """The height layer `layer` (0 … n − 1) is placed up to, m."""
        return (layer + 1) * self.layer_height

    def marker_level(self, layer: int) -> float:
        """The mid-height of layer `layer` as placed, m: its marker line."""
        return (layer + 0.5) * self.layer_height
