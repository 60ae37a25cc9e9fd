"""``neuroctl monitor``: an operator's web page for a running loop (trends, status, set points).

    loopinfo.py  names, units and limits of the loop (deploy file, plant description, status records)
    trends.py    one trend point per status record, the newest N kept
    state.py     the latest record, the trends, set points waiting for the controller's answer
    link.py      the operator transport on its own thread (receives status, sends set points)
    server.py    aiohttp: the page, its WebSocket push, GET /api/status, POST /api/setpoint
    static/      the page (hand-written HTML, CSS and canvas drawing; nothing fetched from outside)

The set-point rule is the loop's own (``SetpointLimits.refusal``), reached through
``neuroctl.operator`` exactly as ``neuroctl setpoint`` reaches it.
"""
