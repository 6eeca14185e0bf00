"""`vinetrain bench`: latency, energy and size per device (the paper's Table I)."""
