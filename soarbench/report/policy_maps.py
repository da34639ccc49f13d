"""The policy maps: each loadable controller that is a function of the observation [tau, w], drawn over
the range the flights observed."""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Sequence

import numpy as np

from soarbench.harness.records import EpisodeRecord
from soarbench.report import analysis as an
from soarbench.report import figures as fg
from soarbench.report.context import Context, role_names
from soarbench.report.document import Bullets, Paragraph, Section
from soarbench.report.formatting import fmt


def _observation_ranges(records: Sequence[EpisodeRecord]) -> tuple[np.ndarray, np.ndarray]:
    """The (tau, w) grid of the policy maps: the range the flights observed, else a default."""
    taus, ws = [], []
    for record in records:
        tau, w = an.column(record, "tau"), an.column(record, "w")
        if tau is not None:
            taus.append(tau[np.isfinite(tau)])
        if w is not None:
            ws.append(w[np.isfinite(w)])
    tau_all = np.concatenate(taus) if taus else np.empty(0)
    w_all = np.concatenate(ws) if ws else np.empty(0)
    # 99.5th percentile: a single gust-driven spike should not squash the map [C]
    tau_limit = float(np.percentile(np.abs(tau_all), 99.5)) if tau_all.size else 50.0
    tau_limit = max(1.0, math.ceil(tau_limit))
    w_low = min(-1.0, math.floor(float(np.min(w_all)))) if w_all.size else -2.0
    w_high = max(1.0, math.ceil(float(np.max(w_all)))) if w_all.size else 8.0
    return np.linspace(-tau_limit, tau_limit, 61), np.linspace(w_low, w_high, 41)


def policy_section(context: Context, load_controllers: bool | Iterable[str]) -> Section:
    section = Section("policy-maps", "Policy maps over the observation (τ, w)", [
        Paragraph("For every controller of the results that declares itself a function of the paper's"
                  " observation [τ, w] (it has policy_map(tau, w) -> (theta, phi)): its commanded pitch θ and"
                  " roll φ over the observed range of τ and w, as the paper's Figures 7 and 13. Only registered"
                  " controllers (entry points) are loaded: a results file is data, and a module:attr name read"
                  " from it is never imported unless asked for (soarbench report --load-controllers).")])
    if load_controllers is False:
        section.blocks.append(Paragraph("controllers were not loaded (load_controllers=False).",
                                        lead="Skipped:"))
        return section
    from soarbench.controllers import make_controller

    tau, w = _observation_ranges(context.records)
    not_maps, failed = [], []
    # the optimal-control references are records, not controllers: nothing to load
    # the training seeds' agents: the selected one's map stands for them
    members = {cid[0] for cid in an.population_members({an.controller_id(r) for r in context.records})}
    names = sorted({r.controller for r in context.records if not an.is_reference(r.controller)} - members,
                   key=lambda name: an.controller_sort_key(name, role_names(context)))
    if load_controllers is True:
        # a name read from the store is data: only what is installed under the registry's names is loaded
        from soarbench.controllers import available_controllers

        registered = available_controllers()
        unregistered = [name for name in names if name not in registered]
        names = [name for name in names if name in registered]
        if unregistered:
            section.blocks.append(Paragraph(", ".join(unregistered),
                                            lead="Not loaded (not registered; --load-controllers loads them):"))
    else:
        chosen = set(load_controllers)
        skipped = [name for name in names if name not in chosen]
        names = [name for name in names if name in chosen]
        if skipped:
            section.blocks.append(Paragraph(", ".join(skipped), lead="Not loaded (not selected):"))
    for name in names:
        try:
            controller = make_controller(name)
        except Exception as error:  # a plug-in that no longer loads: say so, go on
            first_line = str(error).splitlines()[0] if str(error) else ""
            failed.append(f"{name}: {type(error).__name__}: {first_line}")
            continue
        if not callable(getattr(controller, "policy_map", None)):
            not_maps.append(name)
            continue
        try:
            theta, phi = fg.evaluate_policy_map(controller, tau, w)
        except ValueError as error:
            failed.append(f"{name}: {error}")
            continue
        versions = sorted({r.controller_version for r in context.records if r.controller == name})
        loaded = str(getattr(controller, "version", "0"))
        caption = (f"{name} (loaded version {loaded}): commanded θ and φ (deg) over τ in"
                   f" [{fmt(tau[0], 0)}, {fmt(tau[-1], 0)}] and w in [{fmt(w[0], 0)}, {fmt(w[-1], 0)}]"
                   " m/s.")
        if loaded not in versions:
            caption += (f" The records hold version(s) {', '.join(versions)}: the map may differ from what"
                        " flew.")
            context.problems.append(f"policy map of {name}: loaded version {loaded}, records hold"
                                    f" {', '.join(versions)}")
        section.blocks.append(context.figure(
            "policy", (name,), f"policy map {name}", caption,
            functools.partial(fg.policy_map_figure, name, tau, w, theta, phi)))
    if not_maps:
        section.blocks.append(Paragraph(", ".join(not_maps),
                                        lead="Not a function of [τ, w] (no policy_map):"))
    if failed:
        section.blocks.append(Paragraph("these controllers could not be loaded or mapped, so they have no"
                                        " map:", lead="Skipped:"))
        section.blocks.append(Bullets(tuple(failed)))
        context.problems += [f"policy map skipped: {line}" for line in failed]
    return section
