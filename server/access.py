"""Who is asking: the caller of a request, the owner every run and sweep records, and who may read or change
what.

Two modes. *Solo* (loopback, no teacher token): one person, nothing to log in to, everyone may do everything.
*Class* (a teacher token, or a server listening beyond loopback): the teacher may do everything; a student reads
and changes their own runs and sweeps, and reads the teacher's."""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass
from typing import Literal

Role = Literal["solo", "teacher", "student"]
TEACHER_OWNER = "teacher"
STUDENT_PREFIX = "student:"


def student_owner(student_id: str) -> str:
    return STUDENT_PREFIX + student_id


@dataclass(frozen=True)
class Caller:
    """The one who makes a request: the solo user, the teacher, or a student of a class."""

    role: Role
    student_id: str | None = None
    name: str | None = None
    class_id: str | None = None

    @property
    def owner(self) -> str | None:
        """What a run or sweep this caller creates records as its owner: None in solo mode."""
        if self.role == "student":
            assert self.student_id is not None
            return student_owner(self.student_id)
        return TEACHER_OWNER if self.role == "teacher" else None

    @property
    def limited(self) -> bool:
        """Whether the classroom's fair share and bounds apply (to students only)."""
        return self.role == "student"

    @property
    def key(self) -> str:
        """A stable key for what is counted per client (quotas, analyses in flight)."""
        return self.owner or "solo"

    def may_read(self, owner: str | None) -> bool:
        return self.role != "student" or owner in (self.owner, TEACHER_OWNER)

    def may_change(self, owner: str | None) -> bool:
        return self.role != "student" or owner == self.owner

    def visible_owners(self) -> tuple[str, ...] | None:
        """The owners whose runs and sweeps this caller's lists show; None: all of them."""
        return (self.owner or "", TEACHER_OWNER) if self.role == "student" else None


SOLO = Caller("solo")
TEACHER = Caller("teacher", name="Teacher")

LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1", "[::1]"})


def is_loopback(host: str) -> bool:
    """Whether ``host`` (a name or an address, IPv6 with or without brackets) names this machine's loopback."""
    if host.lower() in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False
