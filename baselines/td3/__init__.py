"""TD3 glider agents of the source paper (Aerospace 10(10):895, 2023) and its "optimised TD3".

* :mod:`soarbench.baselines.td3.train` — the paper's "brief" training protocol with stable-baselines3 TD3;
* :mod:`soarbench.baselines.td3.policy` — policies as safetensors + JSON manifest files (never unpickled);
* :mod:`soarbench.baselines.td3.controllers` — the ``td3`` controller (the shipped ``chosen`` actor);
* :mod:`soarbench.baselines.td3.optimised` — the correction module k(w), strategy symmetry, and the
  ``optimised-td3``, ``td3-symmetry`` and ``td3-correction`` controllers;
* :mod:`soarbench.baselines.td3.commands` — plain functions behind ``soarbench train td3`` / ``... correction``.

Tags: [P] stated by the paper, [I] inferred from it, [C] soarbench's choice.
"""
