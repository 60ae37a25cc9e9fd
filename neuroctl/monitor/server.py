"""The monitor's web server (aiohttp): the page, its push channel, the JSON API.

    GET  /               the page (static/index.html; scripts and styles from /static, nothing external)
    GET  /ws             WebSocket: one "init" message (loop info, trend buffers, latest record), then
                         an "update" at most every PUSH_S with the new points and the latest record
    GET  /api/status     the latest status record, the loop info and the trend buffers as JSON
    POST /api/setpoint   {"values": [5.0]} or {"values": "2.5,2"}: checked, sent, answered from the
                         controller's status (200 accepted, 422 refused, 202 unconfirmed, 503 not sent)

Set points change a running plant, so the API refuses requests a browser would send on behalf of
another web site: the body must be ``application/json`` (a cross-site page cannot send that
without a CORS preflight, which is never granted), an ``Origin`` must be this server's own, and the
``Host`` must be the address the server listens on (no DNS rebinding).
"""

from __future__ import annotations

import asyncio
import json
import math
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from aiohttp import WSCloseCode, web

from neuroctl.monitor.link import OperatorLink
from neuroctl.monitor.state import MonitorState
from neuroctl.operator import check_setpoint, parse_values, ramp_time

if TYPE_CHECKING:
    from neuroctl.monitor.loopinfo import LoopInfo
    from neuroctl.runtime.transport.base import Transport

STATIC_DIR = Path(__file__).parent / "static"
PUSH_S = 0.1            # push at most 10 updates a second (a fast SIL run publishes far more records)
IDLE_PUSH_S = 1.0       # and at least one a second, so the page sees the link's age grow
STATE = web.AppKey("state", MonitorState)
CLIENTS = web.AppKey("clients", set)
SETTINGS = web.AppKey("settings", dict)


def build_app(state: MonitorState, link: OperatorLink, *, window_s: float, confirm_timeout_s: float,
              hosts: set[str] | None) -> web.Application:
    app = web.Application(middlewares=[_same_origin(hosts)])
    app[STATE] = state
    app[CLIENTS] = set()
    app[SETTINGS] = {"window_s": window_s, "confirm_timeout_s": confirm_timeout_s, "link": link}
    app.router.add_get("/", _index)
    app.router.add_get("/ws", _websocket)
    app.router.add_get("/api/status", _api_status)
    app.router.add_post("/api/setpoint", _api_setpoint)
    app.router.add_static("/static", STATIC_DIR)
    app.on_startup.append(_start_pusher)
    app.on_shutdown.append(_close_clients)
    return app


def _same_origin(hosts: set[str] | None):
    """Refuse a Host that is not this server (when known) and any Origin other than the Host itself."""
    @web.middleware
    async def middleware(request: web.Request, handler):
        if hosts is not None and request.host not in hosts:
            raise web.HTTPMisdirectedRequest(text=f"this monitor answers to {', '.join(sorted(hosts))} only\n")
        origin = request.headers.get("Origin")
        if origin is not None and origin.split("://", 1)[-1] != request.host:
            raise web.HTTPForbidden(text="cross-origin requests are refused\n")
        return await handler(request)

    return middleware


# --- handlers ---------------------------------------------------------------------------------

async def _index(request: web.Request) -> web.FileResponse:
    return web.FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-cache"})


async def _api_status(request: web.Request) -> web.Response:
    return _json(request.app[STATE].snapshot())


async def _websocket(request: web.Request) -> web.WebSocketResponse:
    ws = web.WebSocketResponse(heartbeat=10.0)
    await ws.prepare(request)
    await ws.send_str(_dumps(_init_message(request.app)))
    request.app[CLIENTS].add(ws)
    try:
        async for _ in ws:  # the page sends nothing; set points go through POST /api/setpoint
            pass
    finally:
        request.app[CLIENTS].discard(ws)
    return ws


async def _api_setpoint(request: web.Request) -> web.Response:
    state, settings = request.app[STATE], request.app[SETTINGS]
    if request.content_type != "application/json":
        return _answer(415, "not_sent", "send the set point as application/json: {\"values\": [5.0]}")
    try:
        body = await request.json()
    except ValueError:
        return _answer(400, "not_sent", "the body is not valid JSON")
    values = _values(body)
    if isinstance(values, str):
        return _answer(400, "not_sent", values)
    names = state.info.outputs
    limits = state.info.setpoint_limits()
    if limits is not None:
        refusal = check_setpoint(values, limits, names)
        if refusal is not None:
            state.event("error", f"set point {_show(values)} refused here: {refusal}")
            return _answer(422, "refused", refusal, reason=refusal.split(":")[0], values=values, where="monitor")
    pending = state.expect(values)
    sent: asyncio.Future = asyncio.get_running_loop().create_future()
    loop = asyncio.get_running_loop()
    settings["link"].submit(values, lambda why: loop.call_soon_threadsafe(_settle, sent, why))
    why = await sent
    if why is not None:
        state.forget(pending)
        state.event("error", f"set point {_show(values)} not sent: {why}")
        return _answer(503, "not_sent", why, values=values)
    timeout = settings["confirm_timeout_s"]
    try:
        outcome, reason = await asyncio.wait_for(asyncio.shield(pending.future), timeout)
    except asyncio.TimeoutError:
        state.forget(pending)
        state.event("warn", f"set point {_show(values)} sent; the controller's status has not shown it "
                            f"within {timeout:g} s")
        return _answer(202, "unconfirmed", f"sent; the controller's status has not shown it within {timeout:g} s",
                       values=values)
    if outcome == "refused":
        text = f"{reason}: the controller refused {_show(values)} (counted in rejected.loop)"
        state.event("error", f"set point {_show(values)} refused by the controller: {reason}")
        return _answer(422, "refused", text, reason=reason, values=values, where="controller")
    if outcome == "unconfirmed":
        state.event("info", f"set point {_show(values)} sent (this status does not carry set points)")
        return _answer(202, "unconfirmed", "sent; this transport's status does not carry the set point",
                       values=values)
    current = (state.latest or {}).get("setpoint")
    ramp = ramp_time(values, current, limits) if limits is not None else 0.0
    text = "accepted by the controller; in force now" if ramp == 0 else \
        f"accepted by the controller; ramping, about {ramp:.3g} s to go at setpoint.max_rate"
    state.event("ok", f"set point {_show(values)} {text}")
    return _answer(200, "accepted", text, values=values, ramp_s=ramp)


def _settle(future: asyncio.Future, why: str | None) -> None:
    if not future.done():
        future.set_result(why)


def _values(body: Any) -> list[float] | str:
    """The set point in a request body, or what is wrong with it."""
    from neuroctl.runtime.yamlconf import UserError

    if not isinstance(body, dict) or "values" not in body:
        return "expected a JSON object {\"values\": [number, ...]} (or a string \"2.5,2\")"
    raw = body["values"]
    if isinstance(raw, str):
        try:
            return parse_values(raw)
        except UserError as exc:
            return str(exc)
    if (not isinstance(raw, list) or not raw
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in raw)):
        return "values must be a non-empty list of numbers"
    if not all(math.isfinite(v) for v in raw):
        return "values must be finite"
    return [float(v) for v in raw]


def _answer(http: int, state: str, message: str, **extra: Any) -> web.Response:
    return _json({"state": state, "message": message, **extra}, status=http)


def _show(values: list[float]) -> str:
    return ", ".join(f"{v:g}" for v in values)


def _json(data: Any, status: int = 200) -> web.Response:
    return web.Response(text=_dumps(data), status=status, content_type="application/json",
                        headers={"Cache-Control": "no-store"})


def _dumps(data: Any) -> str:
    return json.dumps(data, allow_nan=False, separators=(",", ":"))


# --- push ------------------------------------------------------------------------------------

def _init_message(app: web.Application) -> dict[str, Any]:
    state, settings = app[STATE], app[SETTINGS]
    return {"type": "init", "window_s": settings["window_s"], **state.snapshot(), "total": state.trends.total}


async def _start_pusher(app: web.Application) -> None:
    app["pusher"] = asyncio.create_task(_push_loop(app))


async def _push_loop(app: web.Application) -> None:
    state, clients = app[STATE], app[CLIENTS]
    sent_total, sent_events, sent_restarts, sent_records = state.trends.total, state.event_total, 0, 0
    last_push = 0.0
    while True:
        await asyncio.sleep(PUSH_S)
        now = time.monotonic()
        fresh = state.records != sent_records or state.event_total != sent_events or state.info_changed
        if not clients or (not fresh and now - last_push < IDLE_PUSH_S):
            continue
        if state.trends.restarts != sent_restarts or state.info_changed:
            message = _init_message(app)       # a new run or new limits: the page starts over
        else:
            new = min(state.trends.total - sent_total, len(state.trends.points))
            points = list(state.trends.points)[-new:] if new > 0 else []
            events = [e for e in state.events if e["n"] > sent_events]
            message = {"type": "update", "status": state.latest, "link": state.link_summary(),
                       "points": points, "events": events, "total": state.trends.total}
        sent_total, sent_events, sent_restarts = state.trends.total, state.event_total, state.trends.restarts
        sent_records, state.info_changed, last_push = state.records, False, now
        text = _dumps(message)
        for ws in list(clients):
            try:
                await ws.send_str(text)
            except (ConnectionError, RuntimeError):
                clients.discard(ws)


async def _close_clients(app: web.Application) -> None:
    app["pusher"].cancel()
    for ws in list(app[CLIENTS]):
        await ws.close(code=WSCloseCode.GOING_AWAY, message=b"monitor stopping")


# --- running it -----------------------------------------------------------------------------

LOOPBACK = ("127.0.0.1", "::1", "localhost")


def serve(info: LoopInfo, transport: Transport, host: str, port: int, *, capacity: int, window_s: float,
          send_timeout_s: float, confirm_timeout_s: float, announce: Callable[[str], None]) -> None:
    """Join the loop, serve the page until SIGINT/SIGTERM; ``announce(url)`` once it listens."""
    asyncio.run(_serve(info, transport, host, port, capacity=capacity, window_s=window_s,
                       send_timeout_s=send_timeout_s, confirm_timeout_s=confirm_timeout_s, announce=announce))


async def _serve(info: LoopInfo, transport: Transport, host: str, port: int, *, capacity: int, window_s: float,
                 send_timeout_s: float, confirm_timeout_s: float, announce: Callable[[str], None]) -> None:
    from neuroctl.runtime.yamlconf import UserError

    loop = asyncio.get_running_loop()
    state = MonitorState(info, capacity)
    link = OperatorLink(transport, lambda rec: loop.call_soon_threadsafe(state.on_status, rec),
                        send_timeout_s=send_timeout_s)
    await loop.run_in_executor(None, link.start)
    if link.error is not None:
        await loop.run_in_executor(None, link.stop)
        raise UserError(link.error)
    # On loopback the Host header must name this server (a DNS-rebinding page cannot); it is filled
    # in once the port is bound, since --listen 127.0.0.1:0 picks a free one.
    hosts: set[str] | None = set() if host in LOOPBACK else None
    app = build_app(state, link, window_s=window_s, confirm_timeout_s=confirm_timeout_s, hosts=hosts)
    runner = web.AppRunner(app, access_log=None, handle_signals=False)
    try:
        await runner.setup()
        site = web.TCPSite(runner, host, port)
        try:
            await site.start()
        except OSError as exc:
            raise UserError(f"--listen {host}:{port}: cannot listen there ({exc.strerror or exc})") from None
        bound = runner.addresses[0][1] if runner.addresses else port
        if hosts is not None:
            hosts.update({f"localhost:{bound}", f"127.0.0.1:{bound}", f"[::1]:{bound}"})
        stop = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        url = f"http://{_url_host(host)}:{bound}/"
        state.event("info", f"serving {url}; joined the loop over {info.transport}")
        announce(url)
        await stop.wait()
    finally:
        await runner.cleanup()
        await loop.run_in_executor(None, link.stop)


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host
