"""Driver profiles: TOML files with a ``[reward]`` table of :class:`sumo_merge.RewardWeights`."""
