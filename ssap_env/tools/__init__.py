"""Commands that measure the env rather than being part of it.

* :mod:`ssap_env.tools.bench`: speed (env-steps/s, scaling, the kernel chooser under load),
  ``python -m ssap_env.tools.bench``;
* :mod:`ssap_env.tools.reliability`: long-horizon drift and the 10^6-step fuzz as figures,
  ``python -m ssap_env.tools.reliability``.

``python -m ssap_env.bench`` and ``python -m ssap_env.reliability`` (the names before this package) still run.
"""
