"""The references' controller names, the fidelity their records are stored as, and their version.

The version of a reference record is a hash of the soarbench and reference versions and the plant's
integration settings (:func:`reference_version`), so a stored reference is reused only for the model it
was solved on.
"""

from __future__ import annotations

import hashlib

from soarbench.model.plant import SUBSTEPS
from soarbench.optimal.result import OPTIMAL_VERSION, REFERENCE_EPOCH

INTERFACE = "optimal-interface"
AIRFRAME = "optimal-airframe"
CIRCLING = "steady-circling"
REFERENCES = (INTERFACE, AIRFRAME, CIRCLING)


FIDELITY = "sixdof"
"""Every reference is stored as a ``sixdof`` result: it is the ceiling of the benchmark's main (6-DOF)
episodes, and the normalised score pairs records of the same fidelity. The airframe reference's own
model (3-DOF) is named in its ``message``."""


def reference_version(reference: str) -> str:
    """12 hex digits naming what a reference's numbers depend on (module docstring)."""
    settings = {k.value: v for k, v in SUBSTEPS.items()}
    text = f"{REFERENCE_EPOCH}; optimal {OPTIMAL_VERSION}; {reference}; RK4 sub-steps {settings}"
    return hashlib.sha256(text.encode()).hexdigest()[:12]
