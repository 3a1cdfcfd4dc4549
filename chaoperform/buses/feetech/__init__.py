"""Feetech back end: STS (protocol 0) and SCS (protocol 1) through scservo_sdk; tables in tables/."""

from chaoperform.buses.feetech.bus import FeetechBus

__all__ = ["FeetechBus"]
