"""The bottom layer: what every other layer uses and that imports nothing of ours.

``errors``: the root of the errors that mean bad input, and the one line of an error a
user reads; ``interrupts``: blocks that Ctrl-C and SIGTERM wait for; ``progress``: the
progress bars, quiet in CI and in workers; ``heap``: the garbage collector kept off
long-lived objects during a run.
"""

__version__ = "0.1.0"  # the package's version (pyproject.toml's); tags a run that has no git commit
