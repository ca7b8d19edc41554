"""The paper's learners on stable-baselines3 and torch, training against ``SumoMerge-v0``.

Modules, each importing only those listed before it (``tests/agents/test_layering.py``):
``config`` (every learner's settings, torch-free) -> ``records`` (run-folder files) -> ``clock``
-> ``networks`` -> ``evaluation`` -> ``checkpoints`` -> ``callbacks`` -> ``dqn`` -> ``skills`` ->
``skill_set`` -> ``diayn`` -> ``hierarchical`` -> ``train`` (every trainer) -> ``diagnostics``
-> ``curves`` -> ``experiment`` -> ``cli_options`` -> ``cli`` (the ``sumo-merge`` command).
Importing the package imports none of them.
"""
