"""What the records and the shipped files tell of how a controller was trained: the shipped TD3 folder,
and the scenarios each trained controller was trained or selected on (the in-sample runs)."""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable
from pathlib import Path

from soarbench.harness.records import EpisodeRecord
from soarbench.report import analysis as an

# the controllers of the shipped TD3 actor (baselines), trained on soarbench.env.training_scenario() [C]
SHIPPED_TD3 = ("td3", "optimised-td3", "td3-symmetry", "td3-correction")


def shipped_learning_curves() -> Path | None:
    """The shipped TD3 training logs (``baselines/policies/td3``) where the baselines are installed.

    Located with ``importlib.util.find_spec``, which imports nothing: the report reads the CSV files as
    data and depends on no code of ``baselines``. None where they are not installed.
    """
    import importlib.util

    try:
        spec = importlib.util.find_spec("soarbench.baselines")
    except (ImportError, ValueError):
        return None
    for location in (spec.submodule_search_locations or []) if spec else []:
        folder = Path(location) / "policies" / "td3"
        if folder.is_dir():
            return folder
    return None


def in_sample(record: EpisodeRecord, trained: dict[an.ControllerId, frozenset[str]]) -> bool | None:
    """Whether ``record`` flew a scenario its controller was trained or selected on: its ``in_sample``
    metric where the controller declared its training scenarios when it flew, else what ``trained``
    (:func:`training_digests`) knows; None when neither tells."""
    flown = record.metrics.get("in_sample", math.nan)
    if math.isfinite(flown):
        return flown == 1.0
    digests = trained.get(an.controller_id(record))
    return None if digests is None else record.scenario_digest in digests


def _manifest_digests(folder: Path | None) -> dict[str, frozenset[str]]:
    """Weights version (sha256, first 12 hex: TD3Controller.version) -> training scenario digests, from the
    shipped TD3 manifests (``*.json``), read as data; a file that is not one is skipped."""
    import json

    out: dict[str, frozenset[str]] = {}
    for path in sorted(folder.glob("*.json")) if folder is not None else ():
        try:
            manifest = json.loads(path.read_text(encoding="utf-8"))
            training = manifest.get("training") or {}
            digests = [training.get("scenario_digest"), *(training.get("training_scenario_digests") or ()),
                       *(manifest.get("training_scenario_digests") or ())]
            version = str(manifest["weights_sha256"])[:12]
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            continue
        out[version] = frozenset(d for d in digests if isinstance(d, str))
    return out


@functools.cache
def _training_scenario_digest() -> str:
    from soarbench.env import training_scenario

    return training_scenario().digest()


def training_digests(records: Iterable[EpisodeRecord]) -> dict[an.ControllerId, frozenset[str]]:
    """The scenario digests each trained controller of ``records`` was trained on (what the records tell).

    The records carry no training scenario, so this knows the shipped TD3 actor only: a controller named
    as one of :data:`SHIPPED_TD3`, or whose version is a shipped TD3 manifest's weights hash, was trained
    on ``soarbench.env.training_scenario()`` (its digest today) and the scenarios its manifest names; the
    selected agent (the unsuffixed names) also on the flights it was selected on (``chosen.json``).
    """
    by_version = _manifest_digests(shipped_learning_curves())
    out = {}
    for cid in sorted({an.controller_id(r) for r in records}):
        digests = set(by_version.get(cid[1], ()))
        if cid[0] in SHIPPED_TD3 or cid[1] in by_version:
            digests.add(_training_scenario_digest())
            if cid[0] in SHIPPED_TD3:  # the selected agent was chosen on these flights: in-sample for it too
                digests |= _selection_digests(shipped_learning_curves())
            out[cid] = frozenset(digests)
    return out


@functools.cache
def _selection_digests(folder: Path | None) -> frozenset[str]:
    """The scenarios the shipped ``chosen`` TD3 agent was selected on (its manifest's ``selection_suite``)."""
    import json

    from soarbench.suites import SuiteError, load_suite

    try:
        # no folder: None / ... raises TypeError, caught below (no selection known)
        chosen = json.loads((folder / "chosen.json").read_text(  # type: ignore[operator]
            encoding="utf-8")).get("chosen") or {}
        suite = load_suite(str(chosen["selection_suite"]))
    except (OSError, ValueError, KeyError, TypeError, AttributeError, SuiteError):
        return frozenset()
    return frozenset(scenario.digest() for scenario in suite.scenarios)
