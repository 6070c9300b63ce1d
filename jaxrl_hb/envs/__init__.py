"""Environments: the functional protocol, Hopper on MJX, and probe envs for tests."""
