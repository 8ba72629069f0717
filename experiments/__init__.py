"""experiments: what is done *with* the env and the agents — benchmark, paper reproduction, RL training.

The layers read one way: :mod:`gp_overtake_env` (the env) -> :mod:`agents` (the controllers,
one closed loop in :func:`agents.episode.run_episode`) -> ``experiments`` -> ``scripts/``.

* :mod:`experiments.benchmark` — scenario families, episode records, parallel runner, metrics, reports;
* :mod:`experiments.paper` — the paper's overtake, its summary and figures (:mod:`experiments.figures`);
* :mod:`experiments.rl_training` — training the RL baselines (:mod:`experiments.scenario_mixture`,
  :mod:`experiments.learning_curves`);
* :mod:`experiments.render` — a frame with a demo overlay;
* :mod:`experiments.cli` — the ``gp-overtake`` command (``paper``, ``bench``, ``train``, ``render``).
"""
