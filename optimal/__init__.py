"""Optimal-control references for soarbench (SPEC 2): the energy ceilings every controller is scored against.

* :mod:`optimal.interface` — interface-optimal: 1 s (theta, phi) commands through the env's 6-DOF ``Plant.step``;
* :mod:`optimal.airframe` — airframe-optimal: the 3-DOF point mass with continuous (alpha, bank);
* :mod:`optimal.circling` — the steady-circling limit once centred;
* :mod:`optimal.mpc` — ``optimal-mpc``, a clairvoyant receding-horizon controller on the interface NLP;
* :mod:`optimal.references` — the references as results-store records, ``soarbench optimal``;
  its parts :mod:`optimal.names`, :mod:`optimal.plan`, :mod:`optimal.solve`, :mod:`optimal.records`,
  :mod:`optimal.estimate`, :mod:`optimal.improve` (``--improve``) and :mod:`optimal.verify` (``--verify``);
* :mod:`optimal.shipped` — the shipped references file, every entry re-flown before it is used;
* :mod:`optimal.guesses`, :mod:`optimal.limits`, :mod:`optimal.result` — starts, envelope, result types.
"""
