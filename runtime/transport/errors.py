"""The one error a transport raises to its user: it could not open (bad endpoint, no such bus).

A ``UserError``, so ``neuroctl run``/``sim``/``setpoint`` print it as one line and exit 2.
Received data never raises; it is counted (see ``runtime.transport.base``).
"""

from __future__ import annotations

from neuroctl.runtime.yamlconf import UserError


class TransportOpenError(UserError):
    """The transport could not be opened; the message says what and where."""
