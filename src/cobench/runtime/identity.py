"""Servers that prove who they are: the task tree manager signs what it says with its own key.

Every node on the bus holds the transport token, so any of them could serve
``/task_tree/adjust`` and answer in the manager's place, or publish a false
``/task_tree/state``. The agents' keys (:mod:`cobench.runtime.auth`) prove who *asks*; this
module proves who *answers*. The manager holds an Ed25519 private key (:class:`ServerKey`,
``cobench manager-key FILE``); its clients are given only the public key
(:class:`ServerVerifier`, ``--manager-key HEX``) and refuse an answer or a message it did
not sign. A public key cannot sign, so a client, or a rogue holding the token, cannot forge.

What is signed. A reply to a call: the service, a digest of the very request, and the
reply's bytes, so a signed answer cannot be passed off as the answer to another request. A
message on a topic: the topic and the message's bytes (its tree version says how new it is).

How. A signed payload is the JSON object it was, with one more member at its end,
``"signature": "<128 hex digits>"``: readers that do not check signatures see one extra
field; a verifier strips it and checks the signature against the bytes as they were.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
from collections.abc import Callable
from pathlib import Path

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from cobench.runtime.bus import Bus, Subscription

log = logging.getLogger(__name__)

CONTEXT = b"cobench-server-signature-v1"
"""What every signed text starts with (a new scheme gets a new one)."""

KEY_HEX_DIGITS = 64
"""A key, private or public, as lowercase hex (32 bytes)."""

_SUFFIX = re.compile(rb'(?P<comma>,?)"signature":"(?P<signature>[0-9a-f]{128})"\}\Z')
_HEX_KEY = re.compile(r"[0-9a-f]{64}\Z")


class UnverifiedError(ValueError):
    """A reply or message the manager did not sign (or not for this request or topic)."""


def _reply_text(service: str, request: bytes, payload: bytes) -> bytes:
    digest = hashlib.blake2b(request, digest_size=32).digest()
    return b"\0".join([CONTEXT, b"reply", service.encode(), digest, payload])


def _message_text(topic: str, payload: bytes) -> bytes:
    return b"\0".join([CONTEXT, b"message", topic.encode(), payload])


def _attach(payload: bytes, signature: bytes) -> bytes:
    if not (payload.startswith(b"{") and payload.endswith(b"}")):
        raise ValueError("only a JSON object can carry a signature")
    comma = b"" if payload == b"{}" else b","
    return payload[:-1] + comma + b'"signature":"' + signature.hex().encode() + b'"}'


def unsigned(payload: bytes) -> bytes:
    """``payload`` without its signature member, if it has one (for readers that do not check
    it and want the message as it was: a snapshot without a ``signature`` key)."""
    found = _SUFFIX.search(payload)
    if found is None:
        return payload
    return payload[: found.start()] + b"}"


def _detach(payload: bytes) -> tuple[bytes, bytes]:
    found = _SUFFIX.search(payload)
    if found is None:
        raise UnverifiedError("it is not signed (no signature at its end)")
    body = payload[: found.start()] + b"}"
    signature = bytes.fromhex(found["signature"].decode())
    try:
        exact = _attach(body, signature) == payload
    except ValueError:
        exact = False
    if not exact:  # a comma dropped or added: the bytes taken would not be those signed
        raise UnverifiedError(
            "it is not signed as the manager signs (the signature's member is altered)"
        )
    return body, signature


def _check_hex_key(text: str, what: str) -> bytes:
    if not isinstance(text, str) or not _HEX_KEY.match(text):
        raise ValueError(
            f"{what} must be {KEY_HEX_DIGITS} lowercase hex digits (cobench manager-key "
            f"prints it), got {text!r}"
        )
    return bytes.fromhex(text)


class ServerKey:
    """The manager's private key: signs its replies and messages.

    Args:
        seed: the 32-byte Ed25519 private key.
    """

    def __init__(self, seed: bytes) -> None:
        if not isinstance(seed, bytes) or len(seed) != 32:
            raise ValueError("a server key is 32 bytes")
        self._key = Ed25519PrivateKey.from_private_bytes(seed)
        self.public = self._key.public_key().public_bytes_raw().hex()
        """The public key, as hex: what clients are given (``--manager-key``)."""

    @classmethod
    def generate(cls) -> ServerKey:
        """A new random key."""
        return cls(Ed25519PrivateKey.generate().private_bytes_raw())

    @classmethod
    def from_file(cls, path: Path) -> ServerKey:
        """The key in ``path`` (its hex, as :meth:`save` writes); ``ValueError`` saying what is
        wrong with the file."""
        try:
            text = path.read_text().strip()
        except OSError as error:
            raise ValueError(f"cannot read the server key {path}: {error.strerror}") from None
        return cls(_check_hex_key(text, f"the server key in {path}"))

    def save(self, path: Path) -> None:
        """Write the private key's hex to a new file ``path``, readable by its owner only;
        ``FileExistsError`` if there is one (a key is never overwritten)."""
        seed = self._key.private_bytes_raw().hex()
        descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(descriptor, "w") as file:
            file.write(seed + "\n")

    def sign_reply(self, service: str, request: bytes, payload: bytes) -> bytes:
        """``payload``, the reply to ``request`` on ``service``, signed."""
        return _attach(payload, self._key.sign(_reply_text(service, request, payload)))

    def sign_message(self, topic: str, payload: bytes) -> bytes:
        """``payload``, a message on ``topic``, signed."""
        return _attach(payload, self._key.sign(_message_text(topic, payload)))


class ServerVerifier:
    """Checks that replies and messages were signed by the server whose public key it holds.

    Args:
        public: the server's public key as hex (``ServerKey.public``).
    """

    def __init__(self, public: str) -> None:
        self.public = public
        self._key = Ed25519PublicKey.from_public_bytes(_check_hex_key(public, "a manager key"))

    def check_reply(self, service: str, request: bytes, payload: bytes) -> bytes:
        """The reply without its signature; ``UnverifiedError`` saying why if it is not the
        server's reply to this very request."""
        body, signature = _detach(payload)
        try:
            self._key.verify(signature, _reply_text(service, request, body))
        except InvalidSignature:
            raise UnverifiedError(
                f"its signature is not the manager's ({self.public[:16]}...) for this request"
            ) from None
        return body

    def check_message(self, topic: str, payload: bytes) -> bytes:
        """The message without its signature; ``UnverifiedError`` if the server did not sign
        it for ``topic``."""
        body, signature = _detach(payload)
        try:
            self._key.verify(signature, _message_text(topic, body))
        except InvalidSignature:
            raise UnverifiedError(
                f"its signature is not the manager's ({self.public[:16]}...) for {topic}"
            ) from None
        return body

    def accepts_reply(self, service: str, request: bytes) -> Callable[[bytes], str | None]:
        """For ``Bus.call(accept=...)``: None for the server's reply, else why not."""

        def accept(payload: bytes) -> str | None:
            try:
                self.check_reply(service, request, payload)
            except UnverifiedError as error:
                return str(error)
            return None

        return accept


def subscribe_verified(
    bus: Bus, topic: str, callback: Callable[[bytes], None], verifier: ServerVerifier | None
) -> Subscription:
    """``bus.subscribe(topic, callback)`` for the manager's messages: each is given to
    ``callback`` without its signature; with ``verifier``, one the manager did not sign is
    dropped (logged) and never reaches ``callback``."""

    def deliver(payload: bytes) -> None:
        if verifier is None:
            callback(unsigned(payload))
            return
        try:
            body = verifier.check_message(topic, payload)
        except UnverifiedError as error:
            log.warning("dropped a message on %s not from the manager: %s", topic, error)
            return
        callback(body)

    return bus.subscribe(topic, deliver)
