"""The paper's learners on stable-baselines3 and torch, training against ``SumoMerge-v0``.

* :mod:`agents.diayn`: DIAYN skills, a subclass of SB3's SAC (``train_skills``,
  ``skill_diagnostics``); :mod:`agents.skills`: the skill wrappers and the saved ``SkillSet``.
* :mod:`agents.dqn`: the flat low-level DQN baseline; :mod:`agents.hierarchical`: the skill
  options wrapper and the high-level DQN (``train_hrl``).
* :mod:`agents.budget`: training-time and step budgets, periodic greedy evaluation, checkpoints
  and resume, ``train_dqn`` and ``evaluate``; :mod:`agents.config`: ``DqnConfig``, ``HrlConfig``.
* :mod:`agents.cli`: the ``sumo-merge`` command.
"""
