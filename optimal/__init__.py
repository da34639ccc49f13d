"""Optimal-control references for soarbench (SPEC 2): the energy ceilings every controller is scored against.

* :mod:`soarbench.optimal.interface` — interface-optimal: 1 s (theta, phi) commands through the env's 6-DOF
  ``Plant.step``;
* :mod:`soarbench.optimal.airframe` — airframe-optimal: the 3-DOF point mass with continuous (alpha, bank);
* :mod:`soarbench.optimal.circling` — the steady-circling climb once centred;
* :mod:`soarbench.optimal.mpc` — ``optimal-mpc``, a clairvoyant receding-horizon controller on the interface NLP;
* :mod:`soarbench.optimal.references` — the references as results-store records, ``soarbench optimal``;
  its parts :mod:`soarbench.optimal.names`, :mod:`soarbench.optimal.plan`, :mod:`soarbench.optimal.solve`,
  :mod:`soarbench.optimal.records`,
  :mod:`soarbench.optimal.estimate`, :mod:`soarbench.optimal.improve` (``--improve``) and
  :mod:`soarbench.optimal.verify` (``--verify``);
* :mod:`soarbench.optimal.shipped` — the shipped references file, every entry re-flown before it is used;
* :mod:`soarbench.optimal.guesses`, :mod:`soarbench.optimal.limits`, :mod:`soarbench.optimal.result` — starts,
  envelope, result types.
"""
