"""Scenario profiles: TOML files with a ``[scenario]`` table of :class:`sumo_merge.ScenarioConfig`
fields (``ScenarioConfig.from_profile(name)``)."""
