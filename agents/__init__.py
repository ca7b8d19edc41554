"""Learning agents on stable-baselines3 (DIAYN skills, flat DQN, skill-based high-level DQN).

Empty for now: filled by the agents issue.
"""
