"""Hydra scenario presets (``+scenario=<name>``: a family with set parameters), shipped in the wheel."""
