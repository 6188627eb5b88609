"""The teacher token as the server keeps it (its SHA-256 only, compared in constant time), who a request's token
names (``Access``), the back-off after repeated authentication failures from one client address, and one-time
stream tickets."""

from __future__ import annotations

import hashlib
import hmac
import math
import secrets
import time
from collections import OrderedDict, deque
from collections.abc import Callable

from pydantic import SecretStr

from server.access import SOLO, TEACHER, Caller
from server.services.classes import Roster

WINDOW_S = 60.0
MAX_ADDRESSES = 4096  # addresses whose failures are remembered; beyond, the one that failed longest ago is forgotten


def digest(secret: str) -> bytes:
    return hashlib.sha256(secret.encode()).digest()


class Token:
    """The configured token's SHA-256 (the plain token is not kept): a presented token is hashed and compared
    with ``hmac.compare_digest``; without a configured token every request is accepted."""

    def __init__(self, token: SecretStr | None) -> None:
        self._digest = digest(token.get_secret_value()) if token is not None else None

    @classmethod
    def from_digest(cls, sha256: bytes | None) -> Token:
        token = cls(None)
        token._digest = sha256
        return token

    @property
    def required(self) -> bool:
        return self._digest is not None

    def accepts(self, presented: str | None) -> bool:
        if self._digest is None:
            return True
        return presented is not None and hmac.compare_digest(digest(presented), self._digest)


class BackOff:
    """Authentication failures per client address over a sliding ``window_s``: an address with ``limit`` of them
    in the window is refused (429) until the oldest leaves it. A success erases nothing (a guesser's failures
    stay counted, whoever else succeeds); memory is bounded: at most ``limit`` times per address, at most
    ``max_addresses`` addresses. ``clock`` gives seconds (monotonic), for tests."""

    def __init__(self, limit: int, window_s: float = WINDOW_S, max_addresses: int = MAX_ADDRESSES,
                 clock: Callable[[], float] = time.monotonic, what: str = "authentications") -> None:
        self.limit = limit
        self.what = what
        self.window_s = window_s
        self.max_addresses = max_addresses
        self.clock = clock
        self._failures: OrderedDict[str, deque[float]] = OrderedDict()

    def _recent(self, address: str, now: float) -> deque[float] | None:
        times = self._failures.get(address)
        if times is None:
            return None
        while times and times[0] <= now - self.window_s:
            times.popleft()
        if not times:
            del self._failures[address]
            return None
        return times

    def retry_after(self, address: str) -> int | None:
        """Seconds until ``address`` may try again (at least 1), or None if it is not refused."""
        now = self.clock()
        times = self._recent(address, now)
        if times is None or len(times) < self.limit:
            return None
        return max(1, math.ceil(times[0] + self.window_s - now))

    def failed(self, address: str) -> None:
        now = self.clock()
        times = self._recent(address, now)
        if times is None:
            times = self._failures[address] = deque(maxlen=self.limit)
            while len(self._failures) > self.max_addresses:
                self._failures.popitem(last=False)
        else:
            self._failures.move_to_end(address)
        times.append(now)

    def __len__(self) -> int:
        return len(self._failures)

    def refusal(self, address: str, retry_after: int) -> str:
        return (f"too many failed {self.what} from {address}: auth_failures_per_minute = {self.limit} "
                f"(PM1R_AUTH_FAILURES_PER_MINUTE) reached; try again in {retry_after} s")


TICKET_TTL_S = 30.0
MAX_TICKETS = 1024  # tickets not yet used; beyond, the oldest is dropped


class Tickets:
    """Short-lived one-time stream tickets, for the browser (which cannot send a header on a WebSocket): random
    (128 bits and more), kept as their SHA-256 with the caller they were issued to until used or expired, each
    accepted once within ``ttl_s``."""

    def __init__(self, ttl_s: float = TICKET_TTL_S, max_tickets: int = MAX_TICKETS,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.ttl_s = ttl_s
        self.max_tickets = max_tickets
        self.clock = clock
        self._expiry: OrderedDict[bytes, tuple[float, Caller]] = OrderedDict()

    def issue(self, caller: Caller = SOLO) -> str:
        now = self.clock()
        while self._expiry and next(iter(self._expiry.values()))[0] <= now:
            self._expiry.popitem(last=False)
        ticket = secrets.token_urlsafe(24)  # 192 bits
        self._expiry[digest(ticket)] = (now + self.ttl_s, caller)
        while len(self._expiry) > self.max_tickets:
            self._expiry.popitem(last=False)
        return ticket

    def redeem(self, ticket: str) -> Caller | None:
        """Whom ``ticket`` was issued to, if it was issued, is not expired and was not used before (else None); it
        is used up either way."""
        found = self._expiry.pop(digest(ticket), None)
        return found[1] if found is not None and self.clock() < found[0] else None

    def __len__(self) -> int:
        return len(self._expiry)


class Access:
    """Who a presented token names: in solo mode everyone is the solo user; in class mode the teacher's token
    (``teacher``) or a student's (``roster``), else no one."""

    def __init__(self, class_mode: bool, teacher: Token, roster: Roster) -> None:
        self.class_mode = class_mode
        self.teacher = teacher
        self.roster = roster

    def caller(self, presented: str | None) -> Caller | None:
        if not self.class_mode:
            return SOLO
        if presented is None:
            return None
        if self.teacher.accepts(presented):
            return TEACHER
        return self.roster.caller(presented)
