"""The controller interface and the registry.

A controller is any object with

* ``name`` (str), optional ``version`` (str: bump it, or hash the weights, whenever behaviour changes),
* optional ``privileged`` (bool): True if it reads the true air (``Observation.scenario``), as the
  optimal-control references and the clairvoyant MPC do; every output marks such controllers,
* optional ``expensive`` (bool): True leaves it out of ``--controller all`` (name it to run it),
* optional ``trained_fidelities`` (tuple of "sixdof" / "pointmass"): the plants it was trained or
  tuned on; flying it on another is allowed, and every record and report marks it (metric
  ``off_training_fidelity``). Not declared: it claims nothing, nothing is marked,
* optional ``training_scenario_digests`` (strings, ``Scenario.digest()``): the scenarios it was trained or
  selected on; every record of one of them is marked in-sample (metric ``in_sample``). Not declared: it
  claims nothing,
* optional ``weights_files`` (paths): the files its behaviour is read from; without an explicit
  ``version`` the version is a hash of their bytes, so a retrained model is never confused with the old,
* ``reset(scenario, seed)`` before each episode (a non-privileged controller gets a
  :class:`PublicScenario`, nothing that identifies the scenario, and seed 0; a privileged one the true
  Scenario and seed; it may take 5x the per-decision time budget, or
  ``reset_time_budget_s`` seconds if the controller declares that attribute, for one that plans
  before the flight), and
* ``act(observation) -> (pitch_cmd, roll_cmd)`` in radians, once per 1 s step, within the run's
  per-decision time budget (or ``decision_time_budget_s`` if the controller declares a longer one).

Controllers are found by name in the entry-point group ``soarbench.controllers`` (how ``baselines``
and any user package register theirs) or given as ``package.module:attribute``, where the attribute
is a class or a factory callable taking no arguments, or as ``sb3:ALGO:PATH`` (a stable-baselines3
model file, :func:`from_sb3`).

A policy written for the gymnasium environment (observation [tau, w] float32 -> action in [-1, 1]^2)
becomes a controller with :func:`from_policy`, an SB3 model file with :func:`from_sb3`.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import re
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from soarbench import plugins
from soarbench.extras import missing_extra, optional_module_missing

if TYPE_CHECKING:  # annotations only: the controller host imports this module without the simulator
    from soarbench.model.airframe import Airframe
    from soarbench.scenarios import Scenario, StartState

ENTRY_POINT_GROUP = "soarbench.controllers"


@dataclass(frozen=True)
class GliderReading:
    """What a glider reads at one instant (SI units, angles in rad): the fields a controller's
    :class:`Observation` and a flight's :class:`soarbench.flight.FlightObservation` share.

    ``tau`` and ``updraft`` are the paper's observation [P]; the rest is what a real glider measures
    (airspeed sensor, GPS, attitude reference, variometer). Each subclass declares ``energy`` itself
    (g h + V^2/2, J/kg), :class:`Observation` after its ``energy_rate``: both keep their fields' order.
    """

    time: float  # s since the start
    tau: float  # k (w_L - w_R), m/s, k = 100 [P]
    updraft: float  # w at the glider, m/s [P]
    updraft_left: float  # m/s at the left wing tip
    updraft_right: float  # m/s at the right wing tip
    airspeed: float  # m/s
    altitude: float  # h, m
    x: float  # north, m (GPS)
    y: float  # east, m (GPS)
    roll: float  # phi, rad
    pitch: float  # theta, rad
    heading: float  # psi (yaw), rad
    climb_rate: float  # dh/dt, m/s (variometer)


@dataclass(frozen=True)
class Observation(GliderReading):
    """What the glider knows at a decision: its :class:`GliderReading`, the total-energy variometer and
    its energy. ``scenario`` is the true scenario, given only to controllers that declare
    ``privileged = True``.
    """

    energy_rate: float  # total-energy variometer d(h + V^2/2g)/dt over the last step, m/s
    energy: float  # g h + V^2/2, J/kg
    scenario: Scenario | None = None


START_FIELDS = ("x", "y", "h", "airspeed", "heading", "roll", "pitch")  # StartState's, in this order


@dataclass(frozen=True)
class PublicScenario:
    """What a non-privileged controller is told of its scenario in ``reset``: nothing that identifies it.

    The horizon (s), the episode limits (m, m/s), the start state and the glider's own airframe; no name,
    digest, seed, tags or air (``docs/decisions/0008-controller-containment.md``): the paper's agent knows nothing of
    the realisation [P], so the ``seed`` passed with it is always 0 [C]. ``start`` and ``airframe`` are
    built on first use (they import the model), so a controller that never reads them never pays for it.
    """

    horizon: float  # s
    min_altitude: float  # m
    min_airspeed: float  # m/s
    max_airspeed: float  # m/s
    start_values: tuple[float, ...] = field(repr=False)  # START_FIELDS
    airframe_values: Mapping[str, Any] = field(repr=False, compare=False)  # Airframe's fields

    @classmethod
    def of(cls, scenario: Scenario) -> PublicScenario:
        """The public part of ``scenario``."""
        import dataclasses

        return cls(float(scenario.horizon), float(scenario.min_altitude), float(scenario.min_airspeed),
                   float(scenario.max_airspeed), tuple(float(getattr(scenario.start, name)) for name in START_FIELDS),
                   dataclasses.asdict(scenario.airframe))

    @cached_property
    def start(self) -> StartState:
        from soarbench.scenarios import StartState

        return StartState(**dict(zip(START_FIELDS, self.start_values, strict=True)))

    @cached_property
    def airframe(self) -> Airframe:
        from soarbench.model.airframe import Airframe

        return Airframe(**self.airframe_values)


@runtime_checkable
class Controller(Protocol):
    """A soaring controller (module docstring)."""

    name: str

    def reset(self, scenario: PublicScenario | Scenario, seed: int) -> None: ...

    def act(self, observation: Observation) -> tuple[float, float]: ...


class ControllerLoadError(ValueError):
    """A controller that cannot be built: unknown, unimportable, or its constructor raised (one line)."""


class ControllerNotFound(ControllerLoadError):
    """An unknown controller name or an unloadable ``module:attribute``."""


_SPEC = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$")


def available_controllers() -> dict[str, str]:
    """Registered controller names -> their ``module:attribute`` targets, sorted by name."""
    return {ep.name: ep.value for ep in plugins.entry_points(ENTRY_POINT_GROUP)}


class ControllerNeedsExtra(ControllerNotFound):
    """The controller imports an optional dependency, ``module``, that is not installed (:mod:`soarbench.extras`)."""

    def __init__(self, message: str, module: str) -> None:
        super().__init__(message)
        self.module = module


def everyday_controllers() -> list[str]:
    """What ``--controller all`` flies: every registered controller not marked ``expensive`` whose optional
    dependencies are installed (:func:`controllers_needing_extras` names the others)."""
    return [name for name, entry in _loadable_catalogue().items() if "needs" not in entry and not entry["expensive"]]


def controllers_needing_extras() -> dict[str, str]:
    """Registered controllers that cannot load because an optional dependency is missing -> the one-line reason."""
    return {name: str(missing_extra(entry["needs"], name)) for name, entry in _loadable_catalogue().items()
            if "needs" in entry}


CATALOGUE_LIMIT_S = 300.0  # wall seconds for a controller host to import every registered controller's module
_CATALOGUES: dict[tuple, dict[str, dict[str, Any]]] = {}  # (registered, sys.path) -> the catalogue


def _catalogue() -> dict[str, dict[str, Any]]:
    """What each registered controller says of itself once its target is imported (``{"needs": module}``,
    or ``{"expensive": bool, "population": [seeds]}``), learnt in a controller host
    (:meth:`soarbench.harness.host.HostedController.catalogue`), once per registry and import path: a
    plug-in's module runs in that sandbox, never in the process that holds the simulator and the store.
    One that does not load: ``{"error": line}``."""
    registered = available_controllers()
    key = (tuple(registered.items()), tuple(sys.path))
    if key not in _CATALOGUES:
        from soarbench.harness.host import HostedController, HostFault  # the host imports this module

        try:
            host = HostedController("", CATALOGUE_LIMIT_S, readable_for=list(registered))
            try:
                _CATALOGUES[key] = host.catalogue(list(registered), CATALOGUE_LIMIT_S)
            finally:
                host.close()
        except HostFault as fault:
            raise ControllerLoadError(f"the registered controllers could not be listed: {fault}") from None
    return _CATALOGUES[key]


def _loadable_catalogue() -> dict[str, dict[str, Any]]:
    """:func:`_catalogue`, where every registered controller loads (the first that does not is refused)."""
    catalogue = _catalogue()
    for entry in catalogue.values():
        if "error" in entry:
            raise ControllerNotFound(str(entry["error"]))
    return catalogue


def _working_directory_importable() -> None:
    """Put the working directory first on ``sys.path``, as ``python -m``, pytest and uvicorn do.

    So ``--controller my_controller:TauFollower`` finds ``./my_controller.py`` through the installed
    ``soarbench`` command too (a console script's ``sys.path`` starts with its own bin directory).
    """
    cwd = os.getcwd()
    if not any(os.path.abspath(entry or os.curdir) == cwd for entry in sys.path):
        sys.path.insert(0, cwd)


def _load_target(target: str, *, user_given: bool = False) -> Any:
    module_name, _, attribute = target.partition(":")
    if user_given:
        _working_directory_importable()
    try:
        obj: Any = importlib.import_module(module_name)
    except Exception as error:  # an import error of any kind is the user's module, report it in one line
        missing = optional_module_missing(error)
        if missing:
            raise ControllerNeedsExtra(str(missing_extra(missing, f"controller {target!r}")), missing) from None
        raise ControllerNotFound(f"controller {target!r}: cannot import {module_name!r} ({error})") from None
    for part in attribute.split("."):
        if not hasattr(obj, part):
            raise ControllerNotFound(f"controller {target!r}: {module_name!r} has no attribute {attribute!r}")
        obj = getattr(obj, part)
    return obj


def population(name: str) -> tuple[int, ...]:
    """The training seeds of the registered controller ``name`` that fly as ``name@N`` (() for none).

    A registered class offers them with a classmethod ``population()`` (the seeds) and a classmethod
    ``for_seed(seed)`` building the agent of that seed, as the shipped TD3 variants do.
    """
    if name not in available_controllers():
        return ()
    entry = _catalogue()[name]
    if "error" in entry:
        raise ControllerNotFound(str(entry["error"]))
    if "needs" in entry:
        raise ControllerNeedsExtra(str(missing_extra(entry["needs"], f"controller {name!r}")), entry["needs"])
    return tuple(int(seed) for seed in entry["population"])


def _members(factory: Any) -> tuple[int, ...]:
    members = getattr(factory, "population", None)
    return tuple(int(seed) for seed in members()) if callable(members) else ()


def _seeds_or_refuse(spec: str, base: str, seeds: tuple[int, ...]) -> tuple[int, ...]:
    if not seeds:
        raise ControllerNotFound(f"controller {spec!r}: {base!r} has no population of training seeds")
    return seeds


def expand_population(specs: list[str]) -> list[str]:
    """``name@all`` replaced by ``name@N`` for every seed of :func:`population` (other specs as given)."""
    registered = available_controllers()
    expanded: list[str] = []
    for spec in specs:
        base, at, member = spec.rpartition("@")
        if at and member == "all" and base in registered:
            expanded += [f"{base}@{seed}" for seed in _seeds_or_refuse(spec, base, population(base))]
        else:
            expanded.append(spec)
    return expanded


def _population_factory(spec: str, base: str, member: str) -> Callable[[], Controller]:
    """``base@N``: the agent of training seed N of the registered population ``base``."""
    import functools

    factory = _load_target(available_controllers()[base])
    seeds = _seeds_or_refuse(spec, base, _members(factory))
    if not member.isdigit() or int(member) not in seeds:
        raise ControllerNotFound(f"controller {spec!r}: {base!r} has training seeds"
                                 f" {', '.join(map(str, seeds))} (write {base}@N or {base}@all)")
    return functools.partial(factory.for_seed, int(member))


def controller_factory(spec: str) -> Callable[[], Controller]:
    """A no-argument factory for the controller named ``spec`` (registered name, ``name@N`` for a training
    seed of a registered population, ``module:attr`` or ``sb3:ALGO:PATH``)."""
    spec = spec.strip()
    if spec.startswith(SB3_PREFIX):
        return _sb3_factory(spec)
    registered = available_controllers()
    base, at, member = spec.rpartition("@")
    if at and base in registered:
        return _population_factory(spec, base, member)
    if spec in registered:
        target = registered[spec]
    elif _SPEC.match(spec):
        target = spec
    else:
        known = ", ".join(registered) or "none registered"
        raise ControllerNotFound(
            f"controller {spec!r} is not registered (known: {known}) and is not a 'package.module:attribute'"
        )
    factory = _load_target(target, user_given=spec not in registered)
    if not callable(factory):
        raise ControllerNotFound(f"controller {spec!r}: {target!r} is not a class or a factory")
    if spec not in registered:
        _check_factory(spec, factory)
    return factory


def _check_factory(spec: str, factory: Any) -> None:
    """Refuse, before calling it, a ``module:attr`` that cannot build a controller.

    It must be a class with ``reset`` and ``act``, or a factory written in Python (a function, or a
    ``functools.partial`` of one): a built-in such as ``os:abort``, ``os:fork`` or ``time:sleep`` is
    refused without being called.
    """
    import functools
    import inspect

    target = factory.func if isinstance(factory, functools.partial) else factory
    if inspect.isclass(target):
        missing = [name for name in ("reset", "act") if not callable(getattr(target, name, None))]
        if missing:
            raise ControllerNotFound(f"controller {spec!r}: class {target.__qualname__} lacks {', '.join(missing)}"
                                     " (a controller has reset(scenario, seed) and act(observation))")
        return
    if not (inspect.isfunction(target) or inspect.ismethod(target)):
        raise ControllerNotFound(f"controller {spec!r}: must name a controller class (with reset and act) or a"
                                 f" Python factory function returning one, got the {type(target).__name__}"
                                 f" {getattr(target, '__qualname__', target)!r}")


def make_controller(spec: str, factory: Callable[[], Controller] | None = None) -> Controller:
    """Build the controller named ``spec``; checks it has the interface.

    ``factory``: :func:`controller_factory` of ``spec`` looked up before (the controller host builds one
    object per episode without reading the registry each time).

    Raises:
        ControllerLoadError: unknown or unimportable (:class:`ControllerNotFound`), or its constructor
            raised; one line naming the controller and the error.
    """
    factory = factory or controller_factory(spec)
    try:
        controller = factory()
    except (Exception, SystemExit) as error:  # the plug-in's own code (sys.exit too): name it and its error in one line
        first_line = str(error).splitlines()[0] if str(error) else ""
        raise ControllerLoadError(f"controller {spec!r} could not be built: {type(error).__name__}"
                                  f"{': ' + first_line if first_line else ''}") from None
    missing = [name for name in ("name", "reset", "act") if not hasattr(controller, name)]
    if missing:
        raise ControllerNotFound(f"controller {spec!r} lacks {', '.join(missing)} (see soarbench.Controller)")
    trained_fidelities(controller)  # a bad declaration is refused here, before anything flies
    training_scenarios(controller)
    return controller


def controller_version(controller: Any) -> str:
    """The version the controller's records are keyed by.

    Its ``version`` when it declares one; else, for a learned controller that declares its
    ``weights_files``, the hash of their bytes (:func:`file_version`; several files: a hash of their
    hashes), so retrained weights are a new version and never reuse the old one's results; else the
    hash of the source file of its class (:func:`source_version`), so that editing the code never
    reuses the old code's results. ``soarbench run`` says so when it falls back to the source hash.

    Raises:
        ControllerLoadError: no version declared, and the source of its class cannot be read.
    """
    version = getattr(controller, "version", None)
    if version is not None:
        return str(version)
    files = getattr(controller, "weights_files", None)
    if files:
        paths = [files] if isinstance(files, str | os.PathLike) else list(files)
        hashes = [file_version(path) for path in paths]
        return hashes[0] if len(hashes) == 1 else hashlib.sha256("|".join(hashes).encode()).hexdigest()[:16]
    return source_version(controller)


def source_version(controller: Any) -> str:
    """``"source-"`` + sha256 (first 16 hex) of the source file defining the controller's class.

    Raises:
        ControllerLoadError: the class has no readable source file (defined in a REPL or in C).
    """
    import inspect

    cls = type(controller)
    try:
        path = inspect.getsourcefile(cls)
    except TypeError:
        path = None
    if not path or not os.path.isfile(path):
        raise ControllerLoadError(f"controller {getattr(controller, 'name', cls.__qualname__)!r} declares no"
                                  " version and the source of its class cannot be read: set version = '1'"
                                  " on the class (bump it whenever its behaviour changes)")
    return f"source-{file_version(path)}"


def version_note(spec: str, controller: Any) -> str | None:
    """One line when ``controller``'s version is the hash of its source, not a declared version."""
    if getattr(controller, "version", None) is not None or getattr(controller, "weights_files", None):
        return None
    import inspect

    path = inspect.getsourcefile(type(controller)) or "?"
    return (f"controller {spec!r} declares no version: its records are versioned by the hash of"
            f" {os.path.relpath(path)} (set version = '...' on the class to name one; bump it when behaviour changes)")


def controller_id(spec: str, controller: Any) -> str:
    """The name the controller's records are stored and reported under.

    A registered controller: its registry name (``name@N`` for one seed of its population). Any other
    (``module:attr``, ``sb3:ALGO:PATH``): the ``name`` it declares, so one controller is one row however it
    was named on the command line.

    Raises:
        ControllerLoadError: the declared name is not a non-empty one-line string of at most 200
            characters, or it is another registered controller's name.
    """
    spec = spec.strip()
    registered = available_controllers()
    base, at, _ = spec.rpartition("@")
    if spec in registered or (at and base in registered):  # a registered name, or one seed of its population
        return spec
    name = getattr(controller, "name", None)
    if not (isinstance(name, str) and name.strip() and len(name) <= 200 and "\n" not in name
            and name == name.strip()):
        raise ControllerLoadError(f"controller {spec!r}: name must be a non-empty one-line string of at most"
                                  f" 200 characters without surrounding spaces, got {name!r:.80}")
    if name in registered:
        raise ControllerLoadError(f"controller {spec!r} declares name {name!r}, which is the registered"
                                  f" controller {registered[name]!r}: choose another name")
    return name


# soarbench.model.plant.FIDELITIES, written here so that a controller host checks a declaration without
# importing the plant (tests/harness/test_controller_identity.py checks the two agree)
FIDELITY_NAMES = ("sixdof", "pointmass")


def trained_fidelities(controller: Any) -> tuple[str, ...] | None:
    """The fidelities ``controller`` declares it was trained for, or None when it declares none."""
    declared = getattr(controller, "trained_fidelities", None)
    if declared is None:
        return None
    names = (declared,) if isinstance(declared, str) else tuple(declared)
    unknown = [name for name in names if name not in FIDELITY_NAMES]
    if unknown:
        raise ControllerLoadError(f"controller {getattr(controller, 'name', controller)!r}: trained_fidelities"
                                  f" must name {' or '.join(FIDELITY_NAMES)}, got {unknown[0]!r}")
    return tuple(str(name) for name in names)


MAX_TRAINING_SCENARIOS = 100_000


def are_scenario_digests(digests: Any) -> bool:
    """Whether ``digests`` is a sequence of at most MAX_TRAINING_SCENARIOS short strings (scenario digests)."""
    return (isinstance(digests, list | tuple) and len(digests) <= MAX_TRAINING_SCENARIOS
            and all(isinstance(d, str) and 0 < len(d) <= 64 for d in digests))


def training_scenarios(controller: Any) -> tuple[str, ...] | None:
    """The scenario digests ``controller`` declares it was trained or selected on, or None (it declares none)."""
    declared = getattr(controller, "training_scenario_digests", None)
    if declared is None:
        return None
    digests = (declared,) if isinstance(declared, str) else tuple(declared)
    if not are_scenario_digests(digests):
        raise ControllerLoadError(f"controller {getattr(controller, 'name', controller)!r}: training_scenario_digests"
                                  f" must be at most {MAX_TRAINING_SCENARIOS} scenario digests (strings), got"
                                  f" {declared!r:.80}")
    return digests


def is_privileged(controller: Any) -> bool:
    return bool(getattr(controller, "privileged", False))


# --------------------------------------------------------------------------------------------------
# policies of the gymnasium environment as controllers

SB3_PREFIX = "sb3:"


def parameters_version(parameters: Any) -> str:
    """sha256 (first 16 hex) of a policy's parameters: a mapping name -> array (numpy or torch), or an
    object with ``state_dict()`` (a torch module). Names, dtypes, shapes and bytes all count."""
    import numpy as np

    if hasattr(parameters, "state_dict") and callable(parameters.state_dict):
        parameters = parameters.state_dict()
    if not isinstance(parameters, Mapping):
        raise ValueError(f"parameters must be a mapping name -> array or have state_dict(), got "
                         f"{type(parameters).__name__}")
    digest = hashlib.sha256()
    for name in sorted(parameters):
        value = parameters[name]
        if hasattr(value, "detach"):  # torch tensor
            value = value.detach().cpu().numpy()
        array = np.ascontiguousarray(np.asarray(value))
        digest.update(f"{name}|{array.dtype.str}|{array.shape}|".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()[:16]


def file_version(path: str | os.PathLike[str]) -> str:
    """sha256 (first 16 hex) of a weights file's bytes: a retrained file gets a new version."""
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()[:16]


class PolicyController:
    """A controller flying a policy of the gymnasium environment (``soarbench.env``).

    The policy gets exactly the env's observation, ``np.array([tau, w], dtype=np.float32)``, and
    returns an action in [-1, 1]^2 (pitch, roll); like the env, the action is clipped to the box and
    mapped to (theta_cmd, phi_cmd) in rad by :func:`soarbench.env.action_to_command`. A wrong shape or
    a NaN/inf action raises ``ValueError`` (the runner ends that episode as a controller error).
    """

    def __init__(self, policy: Callable[[Any], Any], name: str, version: str) -> None:
        if not callable(policy):
            raise ValueError(f"policy must be callable (observation -> action), got {type(policy).__name__}")
        self.policy, self.name, self.version = policy, str(name), str(version)

    def reset(self, scenario: PublicScenario | Scenario, seed: int) -> None:
        """Nothing to reset: the policy is a function of the observation."""

    def act(self, observation: Observation) -> tuple[float, float]:
        import numpy as np

        from soarbench.command_box import action_to_command, checked_action

        obs = np.array([observation.tau, observation.updraft], dtype=np.float32)
        action = np.asarray(self.policy(obs), dtype=float).reshape(-1)
        command = action_to_command(checked_action(action, (2,)))
        return float(command[0]), float(command[1])


def from_policy(policy: Callable[[Any], Any], name: str, version: str | None = None, *,
                parameters: Any = None) -> PolicyController:
    """A controller from ``policy(obs) -> action`` on the gymnasium env's interface (:class:`PolicyController`).

    Args:
        policy: observation [tau, w] (float32, shape (2,)) -> action in [-1, 1]^2.
        name: the controller's name in results.
        version: its version in results. Default: :func:`parameters_version` of ``parameters``, or of
            ``policy`` itself when it has ``state_dict()`` (a torch module), so retrained weights are
            never taken for stored results of the old ones.
        parameters: the policy's weights (mapping name -> array, or a torch module).

    Raises:
        ValueError: no ``version`` and no parameters to hash it from.
    """
    if version is None:
        source = parameters if parameters is not None else policy
        if parameters is None and not callable(getattr(policy, "state_dict", None)):
            raise ValueError(f"from_policy({name!r}): give version=... or parameters=... (the weights to hash), "
                             "so that results of a changed policy are not reused as this one's")
        version = parameters_version(source)
    return PolicyController(policy, name, version)


def from_sb3(path: str | os.PathLike[str], algo: str = "SAC", name: str | None = None,
             version: str | None = None, deterministic: bool = True) -> PolicyController:
    """A controller from a stable-baselines3 model file (``model.save(path)``); see :mod:`soarbench.sb3`.

    ``version`` defaults to :func:`file_version` of the .zip. The file is loaded without unpickling
    any of its entries (:func:`soarbench.sb3.load_model`).
    """
    from pathlib import Path

    from soarbench.sb3 import from_sb3 as load

    return load(Path(path), algo=algo, name=name, version=version, deterministic=deterministic)


def _sb3_factory(spec: str) -> Callable[[], Controller]:
    """``sb3:ALGO:PATH`` -> a factory loading that model (e.g. ``sb3:SAC:runs/sac/model_0.zip``)."""
    import functools

    algo, _, path = spec[len(SB3_PREFIX):].partition(":")
    if not algo or not path:
        raise ControllerNotFound(f"controller {spec!r}: write sb3:ALGO:PATH, e.g. sb3:SAC:runs/model_0.zip")
    if not os.path.isfile(path):
        raise ControllerNotFound(f"controller {spec!r}: no such model file {path!r}")
    # no name here: the model's default name (soarbench.sb3.from_sb3), so this file flown as sb3:ALGO:PATH
    # and through a factory calling from_sb3(PATH) is one controller, one row
    return functools.partial(from_sb3, path, algo=algo)
