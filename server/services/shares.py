"""Share links: a run's recording fetched without a token by whoever has the link, until it expires or is revoked.

The link carries a random secret (``secrets.token_urlsafe(24)``: 192 bits), which the server keeps as its SHA-256
only: a link is found by its digest, never compared as text, and the index holds no secret. A link opens one
run's recording and nothing else; its run's owner or the teacher makes, lists and revokes its links. What is
kept is in the index (``ClassStore``) and in memory here, and outlives a restart."""

from __future__ import annotations

import hashlib
import secrets
import threading
from collections.abc import Callable
from datetime import UTC, datetime, timedelta

from server.errors import LimitReached, NotFound
from server.store import ClassStore, ShareRow

SECRET_BYTES = 24  # 192 bits


def _iso(moment: datetime) -> str:
    return moment.isoformat(timespec="seconds")


def digest(secret: str) -> bytes:
    return hashlib.sha256(secret.encode()).digest()


class Shares:
    """Every share link of the data directory; its methods may run in threads (one lock orders the writes)."""

    def __init__(self, store: ClassStore, now: Callable[[], datetime] = lambda: datetime.now(UTC)) -> None:
        self.store = store
        self.now = now
        self._lock = threading.Lock()
        self.rows: dict[str, ShareRow] = {r.id: r for r in store.shares()}
        self._by_digest = {r.secret_sha256: r for r in self.rows.values()}

    def working(self, row: ShareRow) -> bool:
        return row.revoked is None and datetime.fromisoformat(row.expires) > self.now()

    def of_run(self, run_id: str) -> list[ShareRow]:
        return [r for r in self.rows.values() if r.run_id == run_id]

    def create(self, run_id: str, owner: str | None, lifetime_s: float, most: int) -> tuple[ShareRow, str]:
        """A new link to the run's recording, and its secret (given once: the server keeps its digest);
        LimitReached beyond ``most`` working links of the run."""
        with self._lock:
            live = sum(self.working(r) for r in self.of_run(run_id))
            if live >= most:
                raise LimitReached(f"limit max_shares_per_run = {most}: run {run_id} has {live} working share links; "
                                   "revoke one (DELETE /api/runs/{id}/shares/{share_id}) or raise "
                                   "PM1R_MAX_SHARES_PER_RUN")
            now = self.now()
            secret = secrets.token_urlsafe(SECRET_BYTES)
            row = ShareRow(id=secrets.token_hex(4), run_id=run_id, secret_sha256=digest(secret), created=_iso(now),
                           expires=_iso(now + timedelta(seconds=lifetime_s)), owner=owner)
            self.store.insert_share(row)
            self.rows[row.id] = row
            self._by_digest[row.secret_sha256] = row
            return row, secret

    def revoke(self, run_id: str, share_id: str) -> ShareRow:
        with self._lock:
            row = self.rows.get(share_id)
            if row is None or row.run_id != run_id:
                raise NotFound(f"share {share_id}: not a share link of run {run_id}")
            if row.revoked is None:
                row.revoked = _iso(self.now())
                self.store.revoke_share(share_id, row.revoked)
            return row

    def opened(self, secret: str) -> ShareRow | str:
        """The link this secret opens, or why it opens nothing (unknown, revoked, expired)."""
        row = self._by_digest.get(digest(secret))
        if row is None:
            return "this share link is unknown: check it with whoever sent it"
        if row.revoked is not None:
            return f"this share link was revoked at {row.revoked}"
        if datetime.fromisoformat(row.expires) <= self.now():
            return f"this share link expired at {row.expires}"
        return row


__all__ = ["SECRET_BYTES", "Shares", "digest"]
