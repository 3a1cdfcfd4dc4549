"""Feetech STS/SCS servos through scservo_sdk (feetech-servo-sdk): driver, wire codec, control tables as data."""

from chaoperform.buses.feetech.driver import FeetechBus

__all__ = ["FeetechBus"]
