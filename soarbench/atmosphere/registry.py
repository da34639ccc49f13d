"""The registry of air components: the built-in kinds and plug-ins of the entry-point group ``soarbench.air``.

A suite file's ``kind = "..."`` and :meth:`soarbench.Scenario.from_dict` find a component's class here
(:func:`component_class`). A plug-in registers as a controller does, in its ``pyproject.toml``::

    [project.entry-points."soarbench.air"]
    lorentz_thermal = "my_thermals:LorentzThermal"

The entry point's name is the component's ``kind``; its target is a frozen dataclass subclassing
:class:`~soarbench.atmosphere.base.AirComponent` (a thermal: :class:`~soarbench.atmosphere.base.Thermal`,
which metrics, initial guesses and figures ask for its centre and core) whose ``kind`` is that name.
soarbench registers its own components the same way (its ``pyproject.toml``); they are also known
without the installed metadata (:data:`BUILTIN_COMPONENTS`) and a plug-in cannot replace one.

A plug-in is imported only when a scenario uses its kind; one that cannot be imported, or does not
name such a class, is refused with one line (:class:`ComponentLoadError`) naming the kind, the target
and the error; listing the kinds (:func:`component_kinds`) imports nothing.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import threading
from collections.abc import Mapping
from types import MappingProxyType

from soarbench import plugins
from soarbench.atmosphere.base import AirComponent
from soarbench.atmosphere.dryden import DrydenTurbulence
from soarbench.atmosphere.thermals import AllenThermal, BellThermal, GedeonThermal
from soarbench.atmosphere.wind import MeanWind

ENTRY_POINT_GROUP = "soarbench.air"

# kind -> class of the components soarbench ships: every component's ``kind`` is unique
BUILTIN_COMPONENTS: Mapping[str, type[AirComponent]] = MappingProxyType({
    cls.kind: cls for cls in (BellThermal, GedeonThermal, AllenThermal, MeanWind, DrydenTurbulence)
})

_LOADED: dict[tuple[str, str], type[AirComponent]] = {}  # (kind, target) -> class, once per process
_LOCK = threading.Lock()


class ComponentLoadError(ValueError):
    """An air-component plug-in that cannot be used: unimportable, or not a component class (one line)."""


def registered_components() -> dict[str, str]:
    """Plug-in kinds -> their ``module:attribute`` targets (the entry points of ``soarbench.air``), sorted.

    The built-in kinds appear here too when soarbench is installed (it registers them); nothing is imported.
    """
    return {ep.name: ep.value for ep in plugins.entry_points(ENTRY_POINT_GROUP)}


def component_kinds() -> list[str]:
    """Every known kind, sorted: the built-in ones and the registered plug-ins'."""
    return sorted(set(BUILTIN_COMPONENTS) | set(registered_components()))


def component_class(kind: str) -> type[AirComponent]:
    """The class of the component ``kind``: a built-in one, else the plug-in registered under that name.

    Raises:
        KeyError: no such kind (:func:`component_kinds` lists the known ones).
        ComponentLoadError: the plug-in cannot be imported or does not name a component class of that
            kind; the one-line message names the kind, the target and the error.
    """
    if kind in BUILTIN_COMPONENTS:
        return BUILTIN_COMPONENTS[kind]
    target = registered_components().get(kind)
    if target is None:
        raise KeyError(kind)
    with _LOCK:
        if (kind, target) not in _LOADED:
            _LOADED[(kind, target)] = _load(kind, target)
        return _LOADED[(kind, target)]


def _load(kind: str, target: str) -> type[AirComponent]:
    where = f"air component plug-in {kind!r} ({target})"
    module_name, _, attribute = target.partition(":")
    try:
        obj: object = importlib.import_module(module_name)
        for part in attribute.split(".") if attribute else ():
            obj = getattr(obj, part)
    except Exception as error:  # noqa: BLE001 - the plug-in's own import, whatever it raises: one line
        reason = " ".join(f"{type(error).__name__}: {error}".split())
        raise ComponentLoadError(f"{where} cannot be loaded: {reason}") from None
    if not (inspect.isclass(obj) and issubclass(obj, AirComponent) and dataclasses.is_dataclass(obj)):
        raise ComponentLoadError(f"{where} must name a dataclass subclassing soarbench.atmosphere.AirComponent"
                                 f" (or Thermal), got {obj!r:.80}")
    if obj.kind != kind:
        raise ComponentLoadError(f"{where}: the class's kind is {obj.kind!r}; it must be the entry point's"
                                 f" name {kind!r}")
    return obj
