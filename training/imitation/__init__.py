"""Learning the minimum-time maneuver from an expert: data, behaviour cloning, aggregation (issue 23).

The expert is :class:`baselines.policies.tracking.TrackingPolicy` (minimum-time plans by IPOPT, tracked
with re-planning, LQR at the end; about 1.004x the bound). The learner is a plain MLP from observation
to action, stored as a stable-baselines3 PPO agent (``model.zip``, ``vecnormalize.pkl``, ``card.json``)
so that the comparison, the loading code, RL fine-tuning (``training.train --init-from``) and the export
take it like any trained agent; it runs no solver and no analytic law (fixed cost per step).

* :mod:`.collect`: episodes flown by the expert, or by a learner with the expert labelling every state it
  visits (DAgger), one ``.npz`` shard per episode (resumable, spread over processes);
  ``python -m training.imitation.collect``;
* :mod:`.bc`: fit the network to the labelled states, write the agent; ``python -m training.imitation.bc``;
* :mod:`.ensemble`: fits of the same data merged into one network that averages them (exact);
  ``python -m training.imitation.ensemble AGENT AGENT ... --out DIR``;
* :mod:`.gated`: a slew network outside a gate, a capture network (and a hold network) inside it;
  ``python -m training.imitation.gated``;
* :mod:`.phases`: where a policy loses its time against the bound (milestones, hand-overs to the expert);
  ``python -m training.imitation.phases AGENT --out DIR``;
* :mod:`.agreement`: a network's actions against the expert's labels per band of the attitude error, on its
  training data or on the states it flies itself; ``python -m training.imitation.agreement AGENT DATA --out DIR``;
* :mod:`.pipeline`: expert data, cloning, DAgger rounds and a validation of every agent, each stage resumable,
  with its wall time in ``pipeline.json``; ``python -m training.imitation.pipeline --out DIR``.

Starts are ``env.reset(seed=seed + i)`` as in ``training.compare``; the collection refuses the
comparison's held-out starts (seed 12345, 1,000 episodes) unless told otherwise.
"""
