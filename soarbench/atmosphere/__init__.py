"""Atmosphere models: thermals, Dryden turbulence and mean wind, summed into an :class:`Air`.

Every model is a frozen dataclass subclassing :class:`AirComponent` (a thermal: :class:`Thermal`); its
numbers travel as a parameter vector, so one compiled CasADi Function serves every scenario of the same
structure. Components register by ``kind`` through the entry-point group ``soarbench.air``, a user's as
soarbench's own (:mod:`soarbench.atmosphere.registry`, :func:`component_class`).
Frame: x north, y east, h up (m); wind (north, east, up) in m/s.
"""

from soarbench.atmosphere.base import Air, AirComponent, Thermal, thermals_of
from soarbench.atmosphere.dryden import (
    DrydenScales,
    DrydenTurbulence,
    TurbulenceIntensity,
    dryden_scales,
)
from soarbench.atmosphere.registry import (
    BUILTIN_COMPONENTS,
    ENTRY_POINT_GROUP,
    ComponentLoadError,
    component_class,
    component_kinds,
    registered_components,
)
from soarbench.atmosphere.thermals import ALLEN_SHAPE_TABLE, AllenThermal, BellThermal, GedeonThermal
from soarbench.atmosphere.wind import MeanWind, drifting

# kind -> class of the built-in components (read-only); with the plug-ins: component_class(kind)
COMPONENT_TYPES = BUILTIN_COMPONENTS

__all__ = [
    "ALLEN_SHAPE_TABLE",
    "BUILTIN_COMPONENTS",
    "COMPONENT_TYPES",
    "ENTRY_POINT_GROUP",
    "Air",
    "AirComponent",
    "AllenThermal",
    "BellThermal",
    "ComponentLoadError",
    "DrydenScales",
    "DrydenTurbulence",
    "GedeonThermal",
    "MeanWind",
    "Thermal",
    "TurbulenceIntensity",
    "component_class",
    "component_kinds",
    "drifting",
    "dryden_scales",
    "registered_components",
    "thermals_of",
]
