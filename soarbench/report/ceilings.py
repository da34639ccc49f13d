"""The ceilings section: for every flight with an interface reference, the best flight known (S's E_opt), what
it rests on, the best stored controller flight, and the other references beside it (issue 29, item 5).

The interface reference is a flight of the scored plant through the agents' command interface, re-flown here:
a lower bound of that interface's true optimum. No relaxation of the 6-DOF plant is built (the 3-DOF airframe
reference is not one: docs/references.md), so no upper bound exists and the distance to the true optimum is
unknown; the other references are shown beside E_opt with their difference, never as a gap.
"""

from __future__ import annotations

import math
from collections import defaultdict

from soarbench.harness.records import EpisodeRecord
from soarbench.report import analysis as an
from soarbench.report.context import Context, fidelity_order
from soarbench.report.document import Block, Paragraph, Section, Table, cell
from soarbench.report.formatting import fmt


def how_found(message: str | None) -> str:
    """How a stored interface reference was found, read from its record's message (the solver writes it)."""
    message = message or ""
    if "soarbench.optimal.attack" in message:  # adopted: an attack's flight beat the solver's
        return "attack flight"
    if "search flight" in message:
        return "search flight"
    if "best flown iterate" in message:
        return "IPOPT iterate"
    if "mirror image" in message:
        return "mirror image"
    if "shipped" in message and "re-flown" in message:
        return "shipped, re-flown"
    if "Solve_Succeeded" in message or "Solved_To_Acceptable_Level" in message:
        return "KKT point"
    return message.split(";")[0][:40] or "—"


INTRO = (
    "Every S divides by E_opt − E_ref, with E_opt the {opt} reference: the best flight known through the scored"
    " plant and the agents' command interface (the global search's flight, IPOPT's, or an attack's that beat"
    " them and was adopted), flown here. It is a lower bound of the true optimum, not the optimum: no relaxation"
    " of the plant is built, so there is no upper bound and the distance to the true optimum is unknown. {others}"
    " `soarbench optimal --attack SUITE` flies searches the solver did not use against the shipped references;"
    " a stored flight above E_opt is listed as a beaten reference.")
OTHERS = ("The other references ({names}) are independent estimates, not relaxations (the 3-DOF point mass charges"
          " the lift of pitch rate with drag and holds the bank to 45°; steady circling is an equilibrium climb):"
          " they lie above or below E_opt, and their difference from it is shown, never as a gap.")


def _best(records: list[EpisodeRecord], indices: list[int], context: Context) -> tuple[int | None, float]:
    """The position of the highest-scoring non-privileged flown record among ``indices``, and its energy."""
    best, energy = None, -math.inf
    for index in indices:
        record = records[index]
        if (an.controller_id(record) in context.privileged or an.is_reference(record.controller)
                or record.controller == an.REFERENCE_CONTROLLER or not an.is_flown(record)):
            continue
        value = an.scored_energy_gain(record)
        if math.isfinite(value) and value > energy:
            best, energy = index, value
    return best, energy


def ceilings_section(context: Context) -> Section | None:
    """One row per (suite, scenario, seed, fidelity) that has an interface reference; None where none has."""
    records = context.records
    optimal = an.OPTIMAL_CONTROLLER
    others = [name for name in an.REFERENCE_NAMES if name != optimal]
    by_pair: dict[tuple, list[int]] = defaultdict(list)
    for index, record in enumerate(records):
        by_pair[an.pair_key(record)].append(index)
    e_ref = an.energies_by_pair(records, an.REFERENCE_CONTROLLER)
    rows, seen, differences = [], set(), defaultdict(list)
    for record in sorted((r for r in records if r.controller == optimal and an.is_flown(r)
                          and math.isfinite(an.scored_energy_gain(r))),
                         key=lambda r: (r.suite, fidelity_order(r.fidelity), r.scenario_name, r.seed)):
        key = an.pair_key(record)
        if (record.suite, key) in seen:
            continue  # one reference per flight (the first version, as S takes it)
        seen.add((record.suite, key))
        e_opt = an.scored_energy_gain(record)
        indices = by_pair[key]
        best, best_energy = _best(records, indices, context)
        span = e_opt - e_ref[key] if key in e_ref else math.nan
        s_best = ((best_energy - e_ref[key]) / span if best is not None and math.isfinite(span)
                  and span >= an.MIN_SCORE_SPAN else math.nan)
        row = [cell(record.suite), cell(record.scenario_name),
               cell(record.seed if key[1] != an.ANY_SEED else "—"), cell(record.fidelity),
               cell(fmt(e_opt), "num"), cell(how_found(record.message)), cell(fmt(span), "num"),
               cell("—" if best is None else f"{context.labels[an.controller_id(records[best])]} {fmt(best_energy)}"),
               cell(fmt(s_best, 2), "warn" if s_best > 1.0 else "num")]
        for name in others:
            values = [an.scored_energy_gain(records[i]) for i in indices
                      if records[i].controller == name and an.is_flown(records[i])]
            value = next((v for v in values if math.isfinite(v)), math.nan)
            row += [cell(fmt(value), "num"), cell(fmt(value - e_opt), "num")]
            if math.isfinite(value):
                differences[name].append(value - e_opt)
        rows.append(tuple(row))
    if not rows:
        return None
    header = ("suite", "scenario", "seed", "fidelity", "E_opt: best flight known (J/kg)", "found as",
              "E_opt − E_ref (J/kg)", "best controller flight (J/kg)", "its S",
              *(text for name in others for text in (f"{name} (J/kg)", f"{name} − E_opt (J/kg)")))
    intro = INTRO.format(opt=optimal, others=OTHERS.format(names=", ".join(others)) if others else "")
    blocks: list[Block] = [Paragraph(intro)]
    for name in others:
        values = differences[name]
        if values:
            above = [v for v in values if v > 0]
            blocks.append(Paragraph(
                f"above E_opt on {len(above)} of the {len(values)} flights where it is stored ({name} − E_opt from"
                f" {fmt(min(values), 1)} to {fmt(max(values), 1)} J/kg).", lead=f"{name}:"))
    blocks.append(Table("ceilings", header, tuple(rows),
                        caption="One row per flight with an interface reference; a deterministic flight's seed is"
                                " \"—\" (every seed flies the same air). \"its S\" above 1: the reference is beaten."
                                " A reference's \"—\": none stored, or its solve failed (listed under Missing or"
                                " failed)."))
    return Section("ceilings", "The ceilings: best flights known", blocks)
