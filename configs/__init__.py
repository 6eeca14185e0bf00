"""The job configs, shipped in the wheel as `vinetrain.configs` (read with importlib.resources)."""
