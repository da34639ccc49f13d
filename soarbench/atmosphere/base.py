"""The air as a sum of symbolic wind components.

Every component of the atmosphere (a thermal, a turbulence realisation, a mean wind) is a frozen
dataclass that knows two things:

* its numeric parameters, as a flat tuple of floats (:meth:`AirComponent.parameters`), and
* a CasADi expression for the wind it adds at a point and a time, written in terms of a *symbolic*
  parameter vector (:meth:`AirComponent.wind`).

Keeping the numbers out of the expression is what lets one compiled ``casadi.Function`` serve every
scenario of the same *structure* (the same kinds of components in the same order): the environment,
the batched simulator and the optimiser pass the numbers in as the ``air`` input.

Frame: x north, y east, h up (metres); the returned wind is (north, east, up) in m/s, so an updraft
is a positive third component. Thermal centre at the origin in the paper's experiments [I].
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import casadi as ca
import numpy as np

Symbolic = Any  # casadi.SX or casadi.MX


class AirComponent:
    """Base of every additive wind component (subclasses are frozen dataclasses).

    Subclasses set ``kind`` (a short stable name, used in scenario files and structure keys) and
    implement :meth:`parameters` and :meth:`wind`.
    """

    kind: ClassVar[str] = ""

    def parameters(self) -> tuple[float, ...]:
        """Numeric parameters, in the order :meth:`wind` reads them."""
        raise NotImplementedError

    def structure(self) -> tuple[str, int]:
        """What fixes the shape of the expression: the kind and the parameter count."""
        return (self.kind, len(self.parameters()))

    def wind(self, params: Symbolic, position: Symbolic, t: Symbolic) -> Symbolic:
        """Wind (north, east, up) in m/s at ``position`` (x north, y east, h up; m) and time ``t`` (s).

        ``params`` is a symbolic column whose entries are, in order, :meth:`parameters`.
        """
        raise NotImplementedError

    def wind_span(self, params: Symbolic, position: Symbolic, offset: Symbolic, t: Symbolic,
                  max_offset: float) -> tuple[Symbolic, Symbolic, Symbolic, Symbolic | None]:
        """Wind at ``position`` (centre), ``position - offset`` (left) and ``position + offset`` (right).

        The fourth value is right - left computed without rounding the two tips' winds first, or None
        where the component has nothing better than their difference (the :class:`Air` then takes the
        difference of its sums, as it would of ``wind`` at the two points). ``max_offset`` (m) bounds
        ``|offset|`` (half the wing span); a component may use it to choose its arithmetic. The default
        evaluates :meth:`wind` at the three points.
        """
        return (self.wind(params, position, t), self.wind(params, position - offset, t),
                self.wind(params, position + offset, t), None)

    def wind_and_gradient(self, params: Symbolic, position: Symbolic,
                          t: Symbolic) -> tuple[Symbolic, Symbolic, Symbolic] | None:
        """(wind, d wind / d position (3 x 3, 1/s), d wind / dt (3, m/s^2)) in closed form, or None (the
        default): the :class:`Air` then differentiates :meth:`wind`'s expression."""
        return None

    def validate(self) -> None:
        """Raise ``ValueError`` naming the field and the allowed range for any bad parameter."""
        for name, value in zip(self.parameter_names(), self.parameters(), strict=True):
            if not math.isfinite(value):
                raise ValueError(f"{self.kind}.{name} must be a finite number, got {value!r}")

    def parameter_names(self) -> tuple[str, ...]:
        """Names of :meth:`parameters` (for messages and provenance)."""
        return tuple(f"p{i}" for i in range(len(self.parameters())))

    # fields that point east (or are an east coordinate) and so change sign under y -> -y
    EAST_FIELDS: ClassVar[frozenset[str]] = frozenset({"y", "drift_east", "east"})

    def mirrored(self) -> AirComponent:
        """The mirror image under y -> -y (left/right mirror checks, ``docs/spec.md`` section 2).

        The default negates the fields in ``EAST_FIELDS``; a component with other east-pointing
        quantities (turbulence's lateral gust) overrides this.
        """
        changes = {f.name: -getattr(self, f.name) for f in dataclasses.fields(self)  # type: ignore[arg-type]
                   if f.name in self.EAST_FIELDS}
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]


class Thermal(AirComponent):
    """Base of every thermal: an updraft with a centre that may drift and a core of some radius.

    What metrics, initial guesses, steady circling and the report ask of a thermal, so that none of
    them tests kind names or duck-types fields. The defaults read the fields ``x``, ``y`` (m),
    ``drift_north``, ``drift_east`` (m/s) and ``radius`` (m); a thermal with another shape overrides
    :meth:`core_radius`.
    """

    def centre(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(north, east) of the centre (m) at time ``t`` (s): x + drift_north t, y + drift_east t."""
        t = np.asarray(t, dtype=float)
        return (float(self.x) + float(self.drift_north) * t,  # type: ignore[attr-defined]
                float(self.y) + float(self.drift_east) * t)  # type: ignore[attr-defined]

    @property
    def drift(self) -> tuple[float, float]:
        """(north, east) velocity of the centre, m/s."""
        return float(self.drift_north), float(self.drift_east)  # type: ignore[attr-defined]

    def core_radius(self, h: float | np.ndarray) -> np.ndarray:
        """Radius (m) of the core at altitude ``h`` (m): inside it a glider counts as in the thermal."""
        return np.full_like(np.asarray(h, dtype=float), float(self.radius))  # type: ignore[attr-defined]


def thermals_of(air: Air) -> list[Thermal]:
    """The thermals of ``air``, in component order."""
    return [c for c in air.components if isinstance(c, Thermal)]


@dataclass(frozen=True)
class Air:
    """The whole wind field: the sum of its components.

    ``Air()`` is still air.
    """

    components: tuple[AirComponent, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "components", tuple(self.components))
        for component in self.components:
            component.validate()

    def structure(self) -> tuple[tuple[str, int], ...]:
        """Hashable key of the expression's shape; equal keys share one compiled Function."""
        return tuple(c.structure() for c in self.components)

    def parameter_vector(self) -> np.ndarray:
        """All components' parameters, concatenated in component order (float64)."""
        values: list[float] = []
        for component in self.components:
            values.extend(component.parameters())
        return np.asarray(values, dtype=float)

    @property
    def n_parameters(self) -> int:
        return sum(len(c.parameters()) for c in self.components)

    def wind(self, params: Symbolic, position: Symbolic, t: Symbolic) -> Symbolic:
        """Total wind (north, east, up) in m/s: the sum of the components' winds."""
        total = ca.DM.zeros(3, 1) if not isinstance(params, (ca.SX, ca.MX)) else type(params).zeros(3, 1)
        offset = 0
        for component in self.components:
            n = len(component.parameters())
            total = total + component.wind(params[offset : offset + n], position, t)
            offset += n
        return total

    def _parts(self, params: Symbolic) -> list[tuple[AirComponent, Symbolic]]:
        parts, offset = [], 0
        for component in self.components:
            n = len(component.parameters())
            parts.append((component, params[offset : offset + n]))
            offset += n
        return parts

    def wind_span(self, params: Symbolic, position: Symbolic, offset: Symbolic, t: Symbolic,
                  max_offset: float) -> tuple[Symbolic, Symbolic, Symbolic, Symbolic]:
        """(centre, left, right, right - left): the wind at ``position`` and ``position -+ offset`` (the wing
        tips; ``max_offset`` bounds ``|offset|``, m) and the span difference, each the components' sum.

        The difference is that of the components' tip sums, plus the closed-form differences of the
        components that have one (:meth:`AirComponent.wind_span`): for an air without such a component,
        the same operations as ``wind(right) - wind(left)``.
        """
        zeros: Any = ca.DM.zeros(3, 1) if not isinstance(params, (ca.SX, ca.MX)) else type(params).zeros(3, 1)
        centre, left, right, plain_left, plain_right, exact = zeros, zeros, zeros, zeros, zeros, None
        for component, part in self._parts(params):
            at_centre, at_left, at_right, difference = component.wind_span(part, position, offset, t, max_offset)
            centre, left, right = centre + at_centre, left + at_left, right + at_right
            if difference is None:
                plain_left, plain_right = plain_left + at_left, plain_right + at_right
            else:
                exact = difference if exact is None else exact + difference
        difference = plain_right - plain_left
        return centre, left, right, difference if exact is None else difference + exact

    def wind_and_gradient(self, params: Symbolic, position: Symbolic,
                          t: Symbolic) -> tuple[Symbolic, Symbolic, Symbolic]:
        """(wind, d wind / d position (3 x 3), d wind / dt (3)) at ``position`` (symbolic) and ``t``.

        Components with a closed-form gradient (:meth:`AirComponent.wind_and_gradient`) give theirs; the
        others' sum is differentiated as an expression (for an air of those only: ``wind`` and its jacobians).
        """
        closed = [(component, part, component.wind_and_gradient(part, position, t))
                  for component, part in self._parts(params)]
        if all(given is None for *_, given in closed):
            wind = self.wind(params, position, t)
            return wind, ca.jacobian(wind, position), ca.jacobian(wind, t)
        zeros = ca.DM.zeros(3, 1) if not isinstance(params, (ca.SX, ca.MX)) else type(params).zeros(3, 1)
        plain = zeros
        for component, part, given in closed:
            if given is None:
                plain = plain + component.wind(part, position, t)
        wind, jacobian, rate = plain, ca.jacobian(plain, position), ca.jacobian(plain, t)
        for *_, given in closed:
            if given is not None:
                wind, jacobian, rate = wind + given[0], jacobian + given[1], rate + given[2]
        return wind, jacobian, rate

    def wind_function(self) -> ca.Function:
        """``wind(position[3], t, air[n]) -> wind[3]`` as a named CasADi Function (for tests, plots)."""
        position = ca.SX.sym("position", 3)
        t = ca.SX.sym("t")
        params = ca.SX.sym("air", self.n_parameters)
        return ca.Function(
            "wind", [position, t, params], [self.wind(params, position, t)],
            ["position", "t", "air"], ["wind"],
        )

    def wind_at(self, position: Sequence[float] | np.ndarray, t: float = 0.0) -> np.ndarray:
        """Numeric wind (north, east, up) in m/s at one point; convenience for tests and reports."""
        value = self.wind_function()(np.asarray(position, dtype=float), t, self.parameter_vector())
        return np.asarray(value, dtype=float).ravel()
