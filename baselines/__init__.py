"""Classical baselines and tools around them, on top of :mod:`ssap_env`.

* :mod:`baselines.policies`: policies acting from observations (analytic, LQR, tracking) and their registry;
* :mod:`baselines.montecarlo`: the paper's law, its closed-loop Monte Carlo engine, campaigns, the paper's report;
* :mod:`baselines.optimal`: minimum-time maneuvers (the ceiling) and the bound beside every policy;
* :mod:`baselines.sweep`: Monte Carlo maps on Ray;
* :mod:`baselines.reporting`, :mod:`baselines.workers`: report tables and the ``--workers`` option.

The modules of the flat layout before these packages (``baselines.policy``, ``baselines.law``, ...) still
import, as the same module objects under their new names, with a ``DeprecationWarning`` naming the new
path; ``python -m baselines.paper`` and the other old commands still run.
"""

from __future__ import annotations

from ssap_env.moved import alias_modules

#: old module -> its module now
MOVED = {
    "baselines.policy": "baselines.policies.analytic",
    "baselines.lqr": "baselines.policies.lqr",
    "baselines.tracking": "baselines.policies.tracking",
    "baselines.evaluation": "baselines.policies.evaluation",
    "baselines.law": "baselines.montecarlo.law",
    "baselines.closed_loop": "baselines.montecarlo.closed_loop",
    "baselines.closed_loop_blocks": "baselines.montecarlo.blocks",
    "baselines.vector_math": "baselines.montecarlo.vector_math",
    "baselines.campaigns": "baselines.montecarlo.campaigns",
    "baselines.rest_to_rest": "baselines.montecarlo.rest_to_rest",
    "baselines.paper": "baselines.montecarlo.paper",
    "baselines.bench": "baselines.montecarlo.bench",
    "baselines.plots": "baselines.montecarlo.plots",
    "baselines.optimal_nlp": "baselines.optimal.nlp",
    "baselines.optimal_cli": "baselines.optimal.cli",
    "baselines.ceiling": "baselines.optimal.ceiling",
    "baselines.sweep_spec": "baselines.sweep.spec",
    "baselines.sweep_engine": "baselines.sweep.engine",
    "baselines.sweep_report": "baselines.sweep.report",
    "baselines.sweep_bench": "baselines.sweep.bench",
}


alias_modules(MOVED)
