"""The closing sections: what is missing or failed, and where the numbers come from (package versions,
commits, controllers, scenario digests, the statistics' seeds)."""

from __future__ import annotations

import importlib.metadata

import soarbench
from soarbench.harness.records import FAILED_STATUSES, Status
from soarbench.report import analysis as an
from soarbench.report import stats as st
from soarbench.report.context import OFF_FIDELITY_MARK, Context, fidelity_order, ordered_ids
from soarbench.report.document import Block, Bullets, Paragraph, Section, Table, cell
from soarbench.report.formatting import seed_ranges

PACKAGES = ("soarbench", "numpy", "scipy", "casadi", "torch", "stable-baselines3", "gymnasium", "matplotlib",
            "jinja2", "aerofiles")
MAX_LISTED = 60  # problems listed one by one; the rest are counted


def problems_section(context: Context) -> Section:
    records = context.records
    errors = [r for r in records if r.status in FAILED_STATUSES]
    failures = [r for r in records if r.status == Status.SOLVER_FAILURE]
    lines = []
    for record in errors:  # controller_error, timeout, controller_crashed, infrastructure_error
        lines.append(f"{record.status.replace('_', ' ')}: {record.suite} / {record.scenario_name} /"
                     f" {record.controller} / {record.fidelity} / seed {record.seed}:"
                     f" {record.message or 'no message'}")
    for record in failures:
        lines.append(f"solver failure: {record.suite} / {record.scenario_name} / {record.controller} /"
                     f" {record.fidelity} / seed {record.seed}: {record.message or 'no message'}")
    for cid, fidelity in sorted(context.off_fidelity, key=lambda item: (fidelity_order(item[1]), item[0])):
        count = sum(1 for r in records if an.controller_id(r) == cid and r.fidelity == fidelity
                    and r.off_training_fidelity)
        lines.append(f"off training fidelity: {context.labels[cid]} flew {count} episodes on {fidelity}, a"
                     f" fidelity it was not trained for (marked {OFF_FIDELITY_MARK})")
    lines += [f"missing reference: {line}" for line in context.scores.missing]
    lines += [f"reference beaten: {line}" for line in context.scores.beats]
    lines += context.problems
    no_trajectory = sum(1 for r in records if not r.trajectory)
    if no_trajectory:
        lines.append(f"{no_trajectory} of {len(records)} records carry no trajectory: their figures, turn"
                     " directions and airspeeds are missing")
    blocks: list = []
    if not records:
        blocks.append(Paragraph("The results hold no episode.", lead="Empty:"))
    if not lines:
        blocks.append(Paragraph("Nothing: every episode flew, both references are present everywhere."))
    else:
        shown = lines[:MAX_LISTED]
        if len(lines) > MAX_LISTED:
            shown.append(f"... and {len(lines) - MAX_LISTED} more")
        blocks.append(Paragraph(f"{len(errors)} controller errors, {len(failures)} solver failures,"
                                f" {len(context.scores.missing)} missing-reference groups,"
                                f" {len(context.scores.beats)} beaten references.", lead="Counts:"))
        blocks.append(Bullets(tuple(shown)))
    return Section("missing", "Missing or failed", blocks)


def _package_version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def provenance_section(context: Context, n_resamples: int) -> Section:
    records = context.records
    commits = sorted({r.git_commit for r in records if r.git_commit})
    versions = sorted({r.soarbench_version for r in records if r.soarbench_version})
    fidelities = sorted({r.fidelity for r in records})
    packages = Table("packages", ("package", "version"),
                     tuple((cell(name), cell(_package_version(name))) for name in PACKAGES),
                     caption="The rendering environment (importlib.metadata).")
    controllers = []
    for cid in ordered_ids(context, records):
        group = [r for r in records if an.controller_id(r) == cid]
        flown_on = ", ".join(sorted({r.fidelity for r in group}, key=fidelity_order))
        controllers.append((cell(cid[0]), cell(cid[1]), cell("yes" if cid in context.privileged else "no"),
                            cell(flown_on), cell(len(group), "num")))
    scenarios = []
    seen = set()
    for record in records:
        key = (record.suite, record.scenario_name, record.scenario_digest, record.fidelity)
        if key in seen:
            continue
        seen.add(key)
        seeds = {r.seed for r in records if (r.suite, r.scenario_name, r.scenario_digest, r.fidelity) == key}
        scenarios.append((cell(record.suite), cell(record.scenario_name), cell(record.scenario_digest),
                          cell(record.fidelity), cell(seed_ranges(seeds))))
    blocks: list[Block] = [
        Bullets((
            f"soarbench rendering this report: {soarbench.__version__}",
            "soarbench versions in the records: " + (", ".join(versions) or "none recorded"),
            "git commits in the records: " + (", ".join(commits) or "none recorded"),
            "fidelities: " + (", ".join(fidelities) or "—"),
            f"episodes: {len(records)}",
            # soarbench.optimal.shipped.USER_SUPPLIED (the core imports no plug-in): references from a user's
            # --shipped FILE
            "references from a user-supplied references file (re-flown, not the package's pinned file): "
            + str(sum("user-supplied references file" in (r.message or "") for r in records)) + " records",
            f"statistics: percentile bootstrap, {n_resamples} resamples, 95 % intervals; numpy Generator"
            f" seeded from {st.BASE_SEED} and a CRC-32 of each cell's key, so every cell is reproducible on"
            " its own",
        )),
        packages,
        Table("controllers", ("controller", "version", "privileged", "fidelities", "episodes"),
              tuple(controllers)),
        Table("scenarios", ("suite", "scenario", "digest", "fidelity", "seeds"), tuple(scenarios),
              caption="Scenario digests (Scenario.digest(): a hash of everything that changes the flight)."),
    ]
    return Section("provenance", "Provenance", blocks)
