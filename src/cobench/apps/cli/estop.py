"""``cobench estop``: engage the emergency stop, release it by name, or show it.

It publishes where the arms' owner listens (docs/safety.md): on the Zenoh bus of a
distributed run (``--connect``), or through the rosbridge gateway of ``cobench demo``
(``--rosbridge ws://127.0.0.1:9090/``), and waits for the owner's ``/emergency_stop/state``
to show it (the last state seen, with what the owner refused, if it never does). Exit 0 when
it does (``--status``: when a state came), 1 when it did not within ``--timeout``, 2 when
nothing could be sent (bad arguments, no bus).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from typing import Any

from cobench.apps.cli import options
from cobench.runtime.nodes.serve import DEFAULT_ENDPOINT

RESEND = 0.2
"""Seconds between sends while no state confirms (a new Zenoh link may miss the first)."""


def add_parser(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``estop`` on the ``cobench`` parser."""
    parser = commands.add_parser(
        "estop",
        help="engage the emergency stop (or --release --by NAME, or --status)",
        description="Engages the emergency stop of the process that owns the arms (the sim "
        "node of a distributed run, over Zenoh; cobench demo, through its rosbridge "
        "gateway) and waits for its state to confirm. It holds until a person releases it: "
        "--release --by NAME. Exit 0 confirmed, 1 refused or not confirmed, 2 not sent.",
    )
    what = parser.add_mutually_exclusive_group()
    what.add_argument("--release", action="store_true", help="release the stop (needs --by)")
    what.add_argument("--status", action="store_true", help="only show the stop's state")
    parser.add_argument("--by", metavar="NAME", help="--release: the person releasing it")
    options.add_connect(
        parser,
        f"the bus of the arms' owner (default {DEFAULT_ENDPOINT})",
        default=None,
        metavar="ENDPOINT",
    )
    parser.add_argument(
        "--rosbridge",
        metavar="URL",
        help="go through a rosbridge gateway instead of Zenoh: cobench demo's ws://127.0.0.1:9090/",
    )
    options.add_token(parser, "the bus's token, if it has one (default: $COBENCH_TOKEN)")
    parser.add_argument(
        "--timeout", type=float, default=3.0, help="seconds to wait for the owner's state"
    )
    options.add_json(parser, "print the owner's state as JSON")
    parser.set_defaults(handler=run_estop)


def run_estop(args: argparse.Namespace) -> int:
    """Send the stop, the release or nothing, and wait for the owner's state."""
    from cobench.runtime.executive.emergency import (
        RELEASE_TOPIC,
        STOP_TOPIC,
        release_payload,
        stop_payload,
    )

    payload: bytes | None
    if args.release:
        if args.by is None:
            return _fail("--release needs --by NAME: the person releasing the stop")
        try:
            payload = release_payload(args.by)
        except ValueError as error:
            return _fail(str(error))
        topic: str | None = RELEASE_TOPIC
    elif args.by is not None:
        return _fail("--by names who releases the stop: give it with --release")
    elif args.status:
        payload, topic = None, None
    else:
        payload, topic = stop_payload(), STOP_TOPIC
    if not (args.timeout > 0):
        return _fail(f"--timeout must be > 0 s, got {args.timeout!r}")
    if args.rosbridge is not None and args.connect is not None:
        return _fail("give --connect (Zenoh) or --rosbridge (a gateway), not both")

    def confirmed(state: dict[str, Any]) -> bool:
        if topic is None:
            return True
        return state.get("engaged") is (not args.release)

    try:
        if args.rosbridge is not None:
            state = _through_rosbridge(args.rosbridge, topic, payload, confirmed, args.timeout)
        else:
            endpoint = args.connect or DEFAULT_ENDPOINT
            state = _through_zenoh(endpoint, args.token, topic, payload, confirmed, args.timeout)
    except (ConnectionError, OSError, ValueError) as error:
        return _fail(str(error))
    if state is None:
        print(
            f"cobench estop: no owner of the arms answered on /emergency_stop/state within "
            f"{args.timeout:g} s",
            file=sys.stderr,
        )
        return 1
    print(json.dumps(state) if args.json else describe(state))
    return 0 if confirmed(state) else 1


def describe(state: dict[str, Any]) -> str:
    """The owner's state in one line."""
    owner = state.get("owner", "?")
    if state.get("engaged"):
        text = f"emergency stop ENGAGED ({owner}): by the {state.get('source')}"
    else:
        by = state.get("released_by")
        text = f"emergency stop released ({owner})" + (f": by {by}" if by else "")
    if state.get("refused"):
        text += f"; refused: {state['refused']}"
    return text


def _fail(message: str) -> int:
    print(f"cobench estop: {message}", file=sys.stderr)
    return 2


def _through_zenoh(
    endpoint: str,
    token: str | None,
    topic: str | None,
    payload: bytes | None,
    confirmed: Callable[[dict[str, Any]], bool],
    timeout: float,
) -> dict[str, Any] | None:
    import threading

    from cobench.runtime.codec import MessageError, decode
    from cobench.runtime.executive.emergency import STATE_TOPIC
    from cobench.runtime.zenoh_bus import ZenohBus, ZenohOptions

    bus = ZenohBus(ZenohOptions(connect=(endpoint,), token=token, connect_timeout=timeout))
    arrived = threading.Condition()
    states: list[dict[str, Any]] = []

    def on_state(message: bytes) -> None:
        try:
            state = decode(message)
        except MessageError:
            return
        if isinstance(state, dict):
            with arrived:
                states.append(state)
                arrived.notify_all()

    try:
        bus.subscribe(STATE_TOPIC, on_state)
        deadline = time.monotonic() + timeout
        while True:
            if topic is not None and payload is not None:
                bus.publish(topic, payload)
            with arrived:
                arrived.wait_for(
                    lambda: any(confirmed(s) for s in states),
                    min(RESEND, max(0.0, deadline - time.monotonic())),
                )
                done = next((s for s in states if confirmed(s)), None)
            if done is not None:
                return done
            if time.monotonic() >= deadline:
                return states[-1] if states else None
    finally:
        bus.close()


def _through_rosbridge(
    url: str,
    topic: str | None,
    payload: bytes | None,
    confirmed: Callable[[dict[str, Any]], bool],
    timeout: float,
) -> dict[str, Any] | None:
    from websockets.exceptions import WebSocketException
    from websockets.sync.client import connect

    from cobench.runtime.executive.emergency import STATE_TOPIC, STOP_TOPIC

    try:
        socket = connect(url, open_timeout=timeout)
    except (WebSocketException, OSError, TimeoutError) as error:
        raise ConnectionError(
            f"could not connect to the rosbridge gateway at {url}: {error}"
        ) from None
    with socket:
        socket.send(
            json.dumps({"op": "subscribe", "topic": STATE_TOPIC, "type": "std_msgs/String"})
        )
        if topic is not None and payload is not None:
            kind = "std_msgs/Bool" if topic == STOP_TOPIC else "std_msgs/String"
            msg = json.loads(payload) if topic == STOP_TOPIC else {"data": payload.decode()}
            socket.send(json.dumps({"op": "advertise", "topic": topic, "type": kind}))
            socket.send(json.dumps({"op": "publish", "topic": topic, "msg": msg}))
        deadline = time.monotonic() + timeout
        last: dict[str, Any] | None = None
        while (left := deadline - time.monotonic()) > 0:
            try:
                frame = json.loads(socket.recv(timeout=left))
            except TimeoutError:
                break
            if frame.get("op") == "status" and frame.get("level") == "error":
                raise ValueError(f"the gateway refused: {frame.get('msg')}")
            if frame.get("op") != "publish" or frame.get("topic") != STATE_TOPIC:
                continue
            try:
                state = json.loads(frame["msg"]["data"])
            except (KeyError, TypeError, ValueError):
                continue
            last = state
            if confirmed(state):
                return dict(state)
        return last
