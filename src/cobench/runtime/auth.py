"""Per-agent authentication of task tree requests: each agent signs with its own key.

The transport token (``--token``) only says that a peer belongs to the deployment, and every
node on the bus holds it. The agents' keys come from another secret, the *agents' secret*
(``--auth-secret``), which only the task manager and the operator hold: ``agent_key`` derives
an agent's key from it, the operator gives each agent's process only its own key, and the
agent signs each request with it: an HMAC-SHA256 over the request's fields and the wall-clock
second it was ``issued``. ``AgentAuthenticator`` checks the signature, that ``issued`` is
within ``window`` seconds of its clock, and that the request is not a replay of one already
refused.

A replay of an accepted request is harmless: the manager answers a ``request_id`` it has
accepted with the original answer and changes nothing. A replay of a *refused* request is not
(the tree may accept it now), so the authenticator remembers, for as long as the window
lasts, the ids of the signed requests the tree refused, and refuses them again as replays.
The memory is bounded: when full, the oldest are forgotten and every request issued no
later than them is refused as too old.

What holds: a process given only its agent's key (and the transport token) cannot act as
any other agent, and clients that reach the manager only through a signer holding some keys
(the rosbridge gateway's web users) are held to the agents it signs for. What does not: the
manager's host and the operator hold the agents' secret, and can act as anyone.
"""

from __future__ import annotations

import hashlib
import heapq
import hmac
import json
import math
import threading
import time
from collections.abc import Callable, Iterable
from typing import Protocol

from cobench.runtime.endpoints import EndpointError, check_token

KEY_CONTEXT = "cobench-agent:"
"""What an agent's id is prefixed with before it is MACed with the agents' secret into its
key."""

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


def agent_key(secret: str, agent: str) -> str:
    """The key of ``agent`` in the deployment whose agents' secret is ``secret`` (hex)."""
    if not secret:
        raise ValueError(
            "an agent key is derived from the agents' secret (--auth-secret): give the secret"
        )
    if not agent:
        raise ValueError("an agent key needs an agent id, got an empty one")
    message = (KEY_CONTEXT + agent).encode("utf-8")
    return hmac.new(secret.encode("utf-8"), message, hashlib.sha256).hexdigest()


def check_secret(secret: str, token: str | None = None) -> str:
    """``secret`` if usable as the agents' secret, else ValueError saying why.

    The same rules as a transport token (8 to 256 printable ASCII characters, no spaces), and
    not the transport ``token`` itself: every node on the bus holds that one, so keys derived
    from it would let any of them act as any agent.
    """
    try:
        check_token(secret)
    except EndpointError:
        raise ValueError(
            "the agents' secret (--auth-secret, $COBENCH_AUTH_SECRET) must be 8 to 256 "
            "printable ASCII characters without spaces"
        ) from None
    if secret == token:
        raise ValueError(
            "the agents' secret (--auth-secret, $COBENCH_AUTH_SECRET) must differ from the "
            "transport token (--token, $COBENCH_TOKEN): every node on the bus holds the token, "
            "so any of them could derive every agent's key; choose another secret"
        )
    return secret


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


def parse_agent_keys(entries: Iterable[str], source: str = "--agent-key") -> dict[str, str]:
    """Agent id to key from ``AGENT=KEY`` entries (the gateway's ``--agent-key``), each key
    checked; ValueError naming the first malformed entry by ``source``, position and agent
    (never by its key, which is a secret)."""
    keys: dict[str, str] = {}
    for number, entry in enumerate(entries, start=1):
        agent, equals, key = (part.strip() for part in entry.partition("="))
        where = f"{source} entry {number}" + (f" (agent {agent!r})" if equals and agent else "")
        if not equals or not agent:
            raise ValueError(
                f"{where} is not AGENT=KEY: expected an agent id, '=' and its key, e.g. "
                "human=KEY with the KEY `cobench agent-key human` prints"
            )
        if agent in keys:
            raise ValueError(f"{where}: agent {agent!r} is given a key twice")
        try:
            keys[agent] = check_key(key, agent)
        except ValueError as error:
            raise ValueError(f"{where}: {error}") from None
    return keys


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
        secret: the agents' secret, from which every agent's key is derived (not the
            transport token, which every node holds).
        window: seconds ``issued`` may differ from ``clock()``, either way.
        clock: wall-clock seconds (``time.time``).
        max_refused: most refused request ids remembered at once.

    ``check`` may be called from any thread; the manager calls it, and ``refused``, from its
    worker, in the order it applies requests.
    """

    def __init__(
        self,
        secret: str,
        *,
        window: float = DEFAULT_WINDOW,
        clock: Callable[[], float] = time.time,
        max_refused: int = DEFAULT_MAX_REFUSED,
    ) -> None:
        if not secret:
            raise ValueError("agent authentication needs the agents' secret, got none")
        if not (math.isfinite(window) and window > 0) or max_refused < 1:
            raise ValueError(
                f"window must be > 0 s and max_refused at least 1, got {window} and {max_refused}"
            )
        self._secret = secret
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
        return agent_key(self._secret, agent)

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
