"""DAgger in one package (docs/policy.md, "DAgger with the expert as labeller"): ``rounds`` runs the
rounds (collect with the current policy flying and the expert labelling, then fine-tune on the aggregate),
``learner`` is the policy that flies a round's collection episodes (named by the collector as a target,
:data:`caveat.expert.collect.LEARNER`), and ``python -m caveat.dagger`` is the entry point. The expert's
side, its look-ahead labels from the map it builds alongside, is
:meth:`caveat.expert.explorers.MapExplorer.plan_ahead`."""
