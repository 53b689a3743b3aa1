"""Hydra experiment configs (``+experiment=<name>``), shipped in the wheel."""
