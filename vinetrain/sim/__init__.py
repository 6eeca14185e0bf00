"""Closed-loop simulation: the SPC controller drives a unicycle robot along the synthetic vineyard's rows."""
