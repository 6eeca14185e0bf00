"""Experiments that measure the pipeline end to end, shared by the scripts in scripts/ and the demo."""
