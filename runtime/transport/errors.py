"""The errors a transport raises to its user: it could not open (bad endpoint, no such bus).

``UserError``s, so ``neuroctl run``/``sim``/``setpoint`` print them as one line.
``TransportOpenError`` exits 2 (a configuration a restart cannot fix); ``TransportUnavailable``
exits 75 (runtime/exit_codes.py): the peer or bus is not there yet, and a service manager retries.
Received data never raises; it is counted (see ``runtime.transport.base``).
"""

from __future__ import annotations

from neuroctl.runtime.yamlconf import UserError


class TransportOpenError(UserError):
    """The transport could not be opened; the message says what and where."""


class TransportUnavailable(TransportOpenError):
    """The peer, router or bus is not there (yet): retrying later may succeed."""

    exit_code = 75  # runtime.exit_codes.EXIT_UNAVAILABLE
