"""How long one planned solve should take, from constants measured on a 2-core machine (:func:`estimate`)."""

from __future__ import annotations

from soarbench.optimal.interface import TURBULENT_INTERFACE_ITERATIONS, is_clairvoyant
from soarbench.optimal.names import AIRFRAME
from soarbench.optimal.plan import ReferenceTask
from soarbench.optimal.search import search_runs
from soarbench.optimal.solve import SEARCH_FAMILIES

# Seconds per IPOPT iteration and per node (one 1 s command) of the compiled interface NLP, exact Hessian
# [measured on this 2-core machine]: serial 9.4 ms (8 nodes, 17 iterations in 1.28 s, nothing else running
# on its core) and 9.8 ms (paper-t2, 100 nodes: 138.6 s for 141 iterations, README "Speed"); in parallel
# (--openmp, both cores) 5.9 ms (82.5 s for the same 141). The high end is a busy machine: 22 ms per node
# and iteration measured with three or four other jobs on the two cores (8 nodes, 17 iterations in 3 s).
_INTERFACE_NODE_ITERATION_S = {False: (0.0094, 0.025), True: (0.0059, 0.025)}
# IPOPT iterations of one cold start, air without turbulence: 17 for the 8 s flight above; the shipped
# 100 s references took 31-299 (optimal/data/references.json, ipopt_iterations); the cap is 300
# (interface_optimal's max_iter). The low end is 15 below 50 nodes, 30 from there.
_INTERFACE_ITERATIONS = (15, 300)
_LONG_FLIGHT_NODES, _LONG_FLIGHT_MIN_ITERATIONS = 50, 30
# Through turbulence, per start (100 nodes): up to TURBULENT_INTERFACE_ITERATIONS (limited-memory, exact)
# iterations; model 3's paper-t6 seed 0 beside two other solves: 400 limited-memory in 253 s (6.3 ms per node),
# exact 4-5 s each (40-60 ms per node); the low ends are half the caps. Building the seed's two NLPs (its
# winds called) took 283 s and 108 s there, on top.
_TURBULENT_PER_NODE_S = ((0.006, 0.015), (0.040, 0.060))
_TURBULENT_NLP_BUILD_S = (120.0, 420.0)
# The airframe reference (2 starts on the 0.5 s grid, then the 0.25 s refinement), per 100 s of horizon:
# 3.8-6.2 s alone, 8-19 s beside other jobs; through turbulence 227-570 s per seed (README "Speed")
_AIRFRAME_PER_100_S = {False: (4.0, 20.0), True: (230.0, 600.0)}
# The global search, CPU seconds per flight and per second of horizon through the batched 6-DOF. In air without
# turbulence it flies the fast vector lanes, buffered: paper-t2, 2983 and 3001 flights of 100 s in 8 s and 5 s,
# idle (1.7e-5 - 2.7e-5); the high end a loaded machine. Through model 3's Dryden field (the exact lanes):
# paper-t6, 3001 flights of 100 s in 47-83 s beside two or three other solves before the lanes (1.6e-4 -
# 2.8e-4; ~3x calm air then, benchmarks/turbulence_speed.py).
_SEARCH_S_PER_FLIGHT_SECOND = {False: (1.7e-5, 8e-5), True: (1.5e-4, 6e-4)}


def estimate(task: ReferenceTask) -> str:
    """One line: how long ``task``'s solve should take on a 2-core machine like the one measured (the
    constants above), from its horizon, its air (turbulence or not), its starts and ``task.openmp``;
    building its NLP the first time comes on top (soarbench.optimal._compile.NLP_BUILD_NOTE)."""
    flight = task.scenario.with_seed(task.air_seed)
    turbulent, nodes = is_clairvoyant(flight), flight.steps
    if task.reference == AIRFRAME:
        low, high = (value * flight.horizon / 100.0 for value in _AIRFRAME_PER_100_S[turbulent])
        how = (f"{flight.horizon:g} s of horizon{', through turbulence' if turbulent else ''}:"
               f" {_AIRFRAME_PER_100_S[turbulent][0]:g}-{_AIRFRAME_PER_100_S[turbulent][1]:g} s per 100 s")
        return f"estimate {_span(low, high)} ({how}), plus building its NLPs the first time"
    if task.mirror_commands:
        return "the mirror image's optimum, mirrored and flown (milliseconds; solved only if it does not fly)"
    starts = max(task.starts + (1 if task.warm_commands else 0) + (1 if task.search_budget else 0), 1)
    runs = len(search_runs(flight, SEARCH_FAMILIES)) if task.search_budget else 0
    search_s = [runs * task.search_budget * flight.horizon * rate for rate in _SEARCH_S_PER_FLIGHT_SECOND[turbulent]]
    searched = (f"; first {runs} global search{'es' if runs > 1 else ''} of {task.search_budget} flights,"
                f" {_span(*search_s)}") if runs else ""
    if turbulent:
        caps = TURBULENT_INTERFACE_ITERATIONS
        low = starts * sum(cap / 2 * nodes * per[0] for cap, per in zip(caps, _TURBULENT_PER_NODE_S, strict=True))
        high = starts * sum(cap * nodes * per[1] for cap, per in zip(caps, _TURBULENT_PER_NODE_S, strict=True))
        calm = ", after this flight's optimum in its mean air (solved once per scenario)" if task.starts else ""
        how = (f"{starts} start{'s' if starts > 1 else ''} x (up to {caps[0]} limited-memory iterations x {nodes}"
               f" nodes x 6-15 ms + up to {caps[1]} exact x {nodes} x 40-60 ms){calm}; building this seed's two"
               f" NLPs {_span(*_TURBULENT_NLP_BUILD_S)}")
        low, high = low + _TURBULENT_NLP_BUILD_S[0], high + _TURBULENT_NLP_BUILD_S[1]
        return f"estimate {_span(low + search_s[0], high + search_s[1])} ({how}{searched})"
    per_node = _INTERFACE_NODE_ITERATION_S[task.openmp]
    fewest = _LONG_FLIGHT_MIN_ITERATIONS if nodes >= _LONG_FLIGHT_NODES else _INTERFACE_ITERATIONS[0]
    low = starts * fewest * nodes * per_node[0]
    high = starts * _INTERFACE_ITERATIONS[1] * nodes * per_node[1]
    how = (f"{starts} start{'s' if starts > 1 else ''} x {fewest}-{_INTERFACE_ITERATIONS[1]}"
           f" IPOPT iterations x {nodes} nodes x {per_node[0] * 1000:.1f}-{per_node[1] * 1000:.0f} ms"
           f" ({'--openmp' if task.openmp else 'serial'})")
    return f"estimate {_span(low + search_s[0], high + search_s[1])} ({how}{searched}), plus building its NLP" \
        " the first time"


def _span(low: float, high: float) -> str:
    """'20 s-3 min' style range of two durations in seconds."""
    def one(seconds: float) -> str:
        return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.0f} min" if seconds < 5400 else \
            f"{seconds / 3600:.1f} h"
    return f"{one(low)}-{one(high)}"
