"""Rigs: the wire protocol (``protocol``), its transports (``link``), a virtual PM1R (``virtual``) and a lane's
controller driving a rig (``drive``). docs/rig.md."""
