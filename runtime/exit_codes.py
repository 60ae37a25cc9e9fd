"""Exit statuses of ``neuroctl`` that a service manager can act on (docs/deploy.md, "A systemd service").

    0   EXIT_OK           a clean stop (SIGTERM, Ctrl-C in a service, --max-steps reached)
    1                     an unexpected failure (a bug): restart
    2   EXIT_CONFIG       a bad configuration or model: restarting cannot fix it, never retried
    75  EXIT_UNAVAILABLE  a peer or bus is not there yet (router down, CAN interface missing or
                          down): retried later (75 is EX_TEMPFAIL of sysexits.h)
    130 EXIT_INTERRUPTED  Ctrl-C at an interactive command
"""

EXIT_OK = 0
EXIT_CONFIG = 2
EXIT_UNAVAILABLE = 75
EXIT_INTERRUPTED = 130
