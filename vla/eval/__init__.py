"""Rollout evaluation: episodes, statistics, tables."""
