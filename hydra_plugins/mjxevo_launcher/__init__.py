"""mjxevo's Hydra launcher (hydra/launcher=batched: batched_launcher.py)."""
