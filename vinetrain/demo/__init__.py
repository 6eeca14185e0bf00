"""`vinetrain demo`: the whole pipeline on the built-in synthetic vineyard, and its HTML report."""
