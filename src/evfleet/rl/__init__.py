"""Gymnasium environment and Stable-Baselines3 glue for learned charge scheduling."""
