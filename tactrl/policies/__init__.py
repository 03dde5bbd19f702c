"""Policies that drive collection: the §3.4.2 velocity-command protocol (DMP and MPC policies live in
``tactrl.primitives`` and ``tactrl.planning``)."""

from ._sectors import RandomSectorPolicy, SectorCommand

__all__ = ["RandomSectorPolicy", "SectorCommand"]
