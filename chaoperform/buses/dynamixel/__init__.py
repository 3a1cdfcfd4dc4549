"""Dynamixel back end: Protocol 2.0 (X series) and 1.0 (AX/MX) through dynamixel_sdk; tables in tables/."""

from chaoperform.buses.dynamixel.bus import DynamixelBus

__all__ = ["DynamixelBus"]
