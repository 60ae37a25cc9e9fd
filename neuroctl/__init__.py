"""neuroctl: command-line entry point; the code lives in ``trainer``, ``runtime`` and ``sim_bridge``."""
