"""Typed exceptions of the client.

Every failure a user can meet is an :class:`ExcavatorError`:

- :class:`ServerUnavailable`: no server answered within the timeout (none running, wrong
  endpoint or server id, or the server went away); a request that timed out raises its
  subclass :class:`RequestTimeout`, which names the server and its key;
- :class:`ServerError` and its subclasses, one per ``ErrorKind`` of ``protocol/WIRE.md``:
  the server refused the request and changed nothing; the exception carries the server's
  message;
- :class:`ProtocolError`: a reply that does not answer the request (bad bytes, wrong id);
- :class:`InvalidAction`: an action the client can reject before sending (wrong shape);
- :class:`AsyncUsageError` (:class:`AlreadyInFlight`, :class:`NothingInFlight`) and
  :class:`InvalidEnvIds`: the vector env's ``send``/``recv`` called out of turn or with
  bad sub-environment ids, refused before anything is sent or changed.
"""

from __future__ import annotations


class ExcavatorError(Exception):
    """Base class of the client's errors."""


class ServerUnavailable(ExcavatorError, TimeoutError):
    """No server answered within the timeout.

    Attributes:
        server_id: the server, where known (else ``None``).
    """

    def __init__(self, message: str, server_id: str | None = None):
        super().__init__(message)
        self.server_id = server_id


class RequestTimeout(ServerUnavailable):
    """A request to a known server got no reply within the timeout (after the client's
    safe retries of a step or reset). Whether the server applied it is not known; the
    client resolves that with the request's sequence number before the session's next
    request.

    Attributes:
        server_id: the server.
        key: its queryable's key expression.
        timeout_s: the timeout, s.
    """

    def __init__(self, message: str, server_id: str, key: str, timeout_s: float):
        super().__init__(message, server_id)
        self.key = key
        self.timeout_s = timeout_s


class ProtocolError(ExcavatorError):
    """A reply that cannot be the answer to the request."""


class InvalidAction(ExcavatorError, ValueError):
    """An action with the wrong shape (checked before anything is sent)."""


class InvalidEnvIds(ExcavatorError, ValueError):
    """Sub-environment ids that ``send`` cannot take (not integers in ``[0, num_envs)``,
    repeated, or none given and no ``recv`` to take them from); nothing was sent."""


class AsyncUsageError(ExcavatorError, RuntimeError):
    """The vector env's asynchronous interface called out of turn; nothing was sent or
    changed."""


class AlreadyInFlight(AsyncUsageError):
    """``send`` (or ``step``) for a sub-environment whose last ``send`` has not been
    returned by ``recv`` yet.

    Attributes:
        env_ids: those sub-environments.
    """

    def __init__(self, message: str, env_ids: list[int]):
        super().__init__(message)
        self.env_ids = env_ids


class NothingInFlight(AsyncUsageError):
    """``recv`` with fewer sub-environments sent and not yet received than it returns
    (``batch_size``): nothing, usually; it would wait for ever."""


class ServerError(ExcavatorError):
    """The server answered with an error reply; nothing changed on the server.

    Attributes:
        kind: the ``ErrorKind`` name, e.g. ``"UnknownSession"``.
        message: the server's message.
    """

    kind = "ServerError"

    def __init__(self, message: str, kind: str | None = None):
        super().__init__(f"{kind or self.kind}: {message}")
        self.message = message
        if kind is not None:
            self.kind = kind


class UnknownSession(ServerError):
    """The session was never created, was closed, or was reclaimed (or the server restarted)."""

    kind = "UnknownSession"


class WrongActionLength(ServerError, ValueError):
    """The action does not have 3 elements."""

    kind = "WrongActionLength"


class NonFiniteAction(ServerError, ValueError):
    """An action element is NaN or infinite."""

    kind = "NonFiniteAction"


class ActionOutOfRange(ServerError, ValueError):
    """An action element is outside [-1, 1]."""

    kind = "ActionOutOfRange"


class VersionMismatch(ServerError):
    """The server speaks another protocol version."""

    kind = "VersionMismatch"


class ServerFull(ServerError):
    """The server holds its maximum number of sessions."""

    kind = "ServerFull"


class InvalidScenario(ServerError, ValueError):
    """The scenario cannot be parsed, or its line is infeasible."""

    kind = "InvalidScenario"


class MalformedMessage(ServerError):
    """The server could not decode the request."""

    kind = "MalformedMessage"


class EpisodeOver(ServerError):
    """The episode has ended: call ``reset``."""

    kind = "EpisodeOver"


class BatchTooLarge(ServerError, ValueError):
    """More items in one batch than the server's ``max_batch``."""

    kind = "BatchTooLarge"


class SequenceMismatch(ServerError):
    """The request's sequence number is not the session's (the message says where the
    session is): the client and the server disagree about the session's history."""

    kind = "SequenceMismatch"


class LimitExceeded(ServerError, ValueError):
    """The scenario exceeds one of the server's admission bounds (``spec.admission``)."""

    kind = "LimitExceeded"


class ReplyTooLarge(ServerError, ValueError):
    """The reply could exceed the wire limit; send fewer ops."""

    kind = "ReplyTooLarge"


class Internal(ServerError):
    """The server failed while handling the request (a server bug, in its log); the
    sessions it was using are closed."""

    kind = "Internal"


class Unavailable(ServerError):
    """The server is overloaded (request queue full); retry later."""

    kind = "Unavailable"


class QuotaExceeded(ServerError):
    """This client holds its most sessions or has its most requests in flight
    (``spec.max_sessions_per_client``, ``spec.max_in_flight_per_client``)."""

    kind = "QuotaExceeded"


_BY_KIND = {c.kind: c for c in (
    UnknownSession, WrongActionLength, NonFiniteAction, ActionOutOfRange, VersionMismatch,
    ServerFull, InvalidScenario, MalformedMessage, EpisodeOver, BatchTooLarge,
    SequenceMismatch, LimitExceeded, ReplyTooLarge, Internal, Unavailable, QuotaExceeded,
)}


def server_error(kind: str, message: str) -> ServerError:
    """The exception for an ``ErrorReply``."""
    cls = _BY_KIND.get(kind)
    return cls(message) if cls is not None else ServerError(message, kind)
