"""Per-agent authentication of task tree requests: each agent signs with its own key.

The transport token (``--token``) only says that a peer belongs to the deployment. On top of
it, every agent gets a key of its own, derived from the token (``agent_key``), and signs each
request with it: an HMAC-SHA256 over the request's fields and the wall-clock second it was
``issued``. ``AgentAuthenticator`` checks the signature, that ``issued`` is within ``window``
seconds of its clock, and that the request is not a replay of one already refused.

A replay of an accepted request is harmless: the manager answers a ``request_id`` it has
accepted with the original answer and changes nothing. A replay of a *refused* request is not
(the tree may accept it now), so the authenticator remembers, for as long as the window
lasts, the ids of the signed requests the tree refused, and refuses them again as replays.
The memory is bounded: when full, the oldest are forgotten and every request issued no
later than them is refused as too old.

Anyone holding the token can derive every agent's key, and a process joining the Zenoh bus
needs the token: against such a process the keys stop mistakes, not malice. Clients that reach
the manager only through a signer holding their keys (the rosbridge gateway's web users) are
held to the agents it signs for.
"""

from __future__ import annotations

import hashlib
import heapq
import hmac
import json
import math
import threading
import time
from collections.abc import Callable
from typing import Protocol

KEY_CONTEXT = "cobench-agent:"
"""What an agent's id is prefixed with before it is MACed with the token into its key."""

SIGNATURE_CONTEXT = "cobench-adjust-v1"
"""The first element of the encoding a request's MAC covers (a new scheme gets a new one)."""

KEY_HEX_DIGITS = 64
"""An agent key, and a MAC: HMAC-SHA256 as lowercase hex."""

DEFAULT_WINDOW = 60.0
"""Seconds a request's ``issued`` may be from the manager's clock, either way."""

DEFAULT_MAX_REFUSED = 65536
"""Most refused request ids remembered at once (within the window)."""

_HEX = frozenset("0123456789abcdef")


class Signable(Protocol):
    """The fields a signature covers (an ``AdjustRequest``), and the signature itself."""

    @property
    def op(self) -> str: ...
    @property
    def node(self) -> str: ...
    @property
    def agent(self) -> str: ...
    @property
    def request_id(self) -> str | None: ...
    @property
    def issued(self) -> float | None: ...
    @property
    def mac(self) -> str | None: ...


class AuthenticationError(ValueError):
    """A request's signature is missing, wrong, stale or replayed; ``kind`` says which.

    Kinds: ``missing`` (no ``mac``, ``issued`` or ``request_id``), ``signature`` (not made
    with the agent's key over these fields), ``window`` (issued too far from now), ``replay``
    (the request was refused before).
    """

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


def agent_key(token: str, agent: str) -> str:
    """The key of ``agent`` in the deployment whose shared secret is ``token`` (hex)."""
    if not token:
        raise ValueError("an agent key is derived from the deployment's token: give a token")
    if not agent:
        raise ValueError("an agent key needs an agent id, got an empty one")
    message = (KEY_CONTEXT + agent).encode("utf-8")
    return hmac.new(token.encode("utf-8"), message, hashlib.sha256).hexdigest()


def check_key(key: str, agent: str = "") -> str:
    """``key`` if it looks like an agent key (64 lowercase hex digits), else ValueError."""
    if len(key) != KEY_HEX_DIGITS or not _HEX.issuperset(key):
        whose = f" of agent {agent!r}" if agent else ""
        raise ValueError(
            f"the agent key{whose} must be {KEY_HEX_DIGITS} lowercase hex digits, as "
            f"`cobench agent-key {agent or 'AGENT'}` prints it; got {len(key)} characters"
            + ("" if len(key) != KEY_HEX_DIGITS else " that are not all hex digits")
        )
    return key


def signed_bytes(request: Signable) -> bytes:
    """The canonical encoding of the fields a MAC covers: a JSON array, ASCII only."""
    if request.request_id is None or request.issued is None:
        raise ValueError("a signed request needs a request_id and an issued time")
    if not math.isfinite(request.issued):
        raise ValueError(f"issued must be a finite number of seconds, got {request.issued!r}")
    fields = [
        SIGNATURE_CONTEXT,
        request.op,
        request.node,
        request.agent,
        request.request_id,
        repr(float(request.issued)),
    ]
    return json.dumps(fields, ensure_ascii=True, separators=(",", ":")).encode("ascii")


def sign(key: str, request: Signable) -> str:
    """The MAC of ``request`` (its ``mac`` field aside) with the agent ``key`` (hex)."""
    return hmac.new(key.encode("ascii"), signed_bytes(request), hashlib.sha256).hexdigest()


class AgentAuthenticator:
    """Checks that each request was signed by its agent, recently, and not refused before.

    Args:
        token: the deployment's shared secret, from which every agent's key is derived.
        window: seconds ``issued`` may differ from ``clock()``, either way.
        clock: wall-clock seconds (``time.time``).
        max_refused: most refused request ids remembered at once.

    ``check`` may be called from any thread; the manager calls it, and ``refused``, from its
    worker, in the order it applies requests.
    """

    def __init__(
        self,
        token: str,
        *,
        window: float = DEFAULT_WINDOW,
        clock: Callable[[], float] = time.time,
        max_refused: int = DEFAULT_MAX_REFUSED,
    ) -> None:
        if not token:
            raise ValueError("agent authentication needs the deployment's token, got none")
        if not (math.isfinite(window) and window > 0) or max_refused < 1:
            raise ValueError(
                f"window must be > 0 s and max_refused at least 1, got {window} and {max_refused}"
            )
        self._token = token
        self.window = window
        self.clock = clock
        self.max_refused = max_refused
        self._lock = threading.Lock()
        self._refused: dict[str, tuple[float, str]] = {}  # request_id -> (issued, code)
        self._by_issued: list[tuple[float, str]] = []  # heap of (issued, request_id)
        self._latest = -math.inf  # the latest clock reading: the window never moves back
        self._floor = -math.inf  # requests issued no later than this are refused as old

    def key(self, agent: str) -> str:
        """The key ``agent`` signs with (what ``cobench agent-key`` prints)."""
        return agent_key(self._token, agent)

    def check(self, request: Signable) -> None:
        """Return if ``request`` is authentic; ``AuthenticationError`` saying why if not."""
        if request.mac is None or request.issued is None or request.request_id is None:
            missing = [
                name
                for name, value in (
                    ("mac", request.mac),
                    ("issued", request.issued),
                    ("request_id", request.request_id),
                )
                if value is None
            ]
            raise AuthenticationError(
                "missing",
                f"missing signature: this manager authenticates agents, and the request has no "
                f"{', '.join(missing)}; expected 'request_id', 'issued' (wall-clock seconds) "
                f"and 'mac' (HMAC-SHA256 with agent {request.agent!r}'s key, from "
                "`cobench agent-key`, e.g. `cobench tasks ... --agent-key KEY`)",
            )
        if not math.isfinite(request.issued):
            raise AuthenticationError(
                "window", f"issued must be a finite number of seconds, got {request.issued!r}"
            )
        expected = sign(self.key(request.agent), request)
        if not hmac.compare_digest(request.mac.encode("utf-8"), expected.encode("ascii")):
            raise AuthenticationError(
                "signature",
                f"wrong agent key: the request is not signed with agent {request.agent!r}'s key "
                "(or was changed after signing); expected a mac made over op, node, agent, "
                f"request_id and issued with the key `cobench agent-key {request.agent}` prints",
            )
        with self._lock:
            now = self.clock()
            self._latest = max(self._latest, now)
            self._expire()
            self._check_window(request.issued, now)
            earlier = self._refused.get(request.request_id)
        if earlier is not None:
            raise AuthenticationError(
                "replay",
                f"replay of a refused request: request_id {request.request_id!r} was already "
                f"refused ({earlier[1]}); a refused request cannot be sent again, expected a new "
                "request with a fresh request_id",
            )

    def _check_window(self, issued: float, now: float) -> None:
        if issued > now + self.window:
            why = f"{issued - now:.1f} s ahead of the manager's clock"
        elif issued <= self._latest - self.window:
            why = f"{self._latest - issued:.1f} s behind the manager's clock"
        elif issued <= self._floor:
            why = (
                "no later than refused requests this manager had to forget (too many "
                "refusals within the window)"
            )
        else:
            return
        raise AuthenticationError(
            "window",
            f"issued too far from now: issued at {issued:.3f}, {why}; expected within "
            f"{self.window:g} s of {now:.3f} (sign each request when sending it, and keep the "
            "clocks in sync)",
        )

    def refused(self, request: Signable, code: str) -> None:
        """Remember that the tree refused the authentic ``request`` (with ``code``), so that a
        replay of it is refused too, as long as it is within the window."""
        if request.request_id is None or request.issued is None:
            return
        with self._lock:
            if request.request_id in self._refused:
                return
            self._refused[request.request_id] = (request.issued, code)
            heapq.heappush(self._by_issued, (request.issued, request.request_id))
            while len(self._refused) > self.max_refused:
                issued, dropped = self._pop_oldest()
                if dropped:
                    self._floor = max(self._floor, issued)

    def forget(self, request_ids: list[str]) -> None:
        """Drop these refusals (their answers were lost, e.g. not persisted: they may be
        sent again)."""
        with self._lock:
            for request_id in request_ids:
                self._refused.pop(request_id, None)

    @property
    def remembered(self) -> int:
        """Refused request ids remembered now."""
        with self._lock:
            return len(self._refused)

    def _expire(self) -> None:
        """Forget refusals issued before the window: their replays are refused as old."""
        oldest = self._latest - self.window
        while self._by_issued and self._by_issued[0][0] <= oldest:
            self._pop_oldest()

    def _pop_oldest(self) -> tuple[float, bool]:
        """Pop the heap's oldest entry: (its issued time, whether it was still remembered)."""
        issued, request_id = heapq.heappop(self._by_issued)
        entry = self._refused.get(request_id)
        if entry is None or entry[0] != issued:
            return issued, False  # forgotten, or remembered again under a later issued time
        del self._refused[request_id]
        return issued, True
