"""`python -m vinetrain`, which is also how `torchrun ... -m vinetrain train` starts the CLI."""

from vinetrain.cli import main

main()
