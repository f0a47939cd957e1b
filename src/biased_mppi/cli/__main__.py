"""``python -m biased_mppi.cli``: the ``biased-mppi`` command (how child processes are started)."""

from biased_mppi.cli import main

main()
