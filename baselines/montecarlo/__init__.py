"""The paper's controller in continuous time and its Monte Carlo engine.

* :mod:`.law`: the nested singular-perturbation law (Sections 3.2-3.4), compiled;
* :mod:`.closed_loop`: the law inside every RK4 stage, run by run; :mod:`.blocks`: the same, 8 runs per
  vectorized block, in two builds (libm, exact; simd, opt-in, with :mod:`.vector_math`);
* :mod:`.campaigns`: Table 1's campaigns; :mod:`.rest_to_rest`: Section 4.1's maneuvers;
* :mod:`.paper`: ``python -m baselines.montecarlo.paper``, the paper's report (with :mod:`.plots`);
* :mod:`.bench`: ``python -m baselines.montecarlo.bench``, the engine's speed.
"""
