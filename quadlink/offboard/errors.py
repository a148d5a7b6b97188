"""What the offboard program raises when a flight step fails: a module of its own, so the
command line maps it to an exit status without importing the compiled controller."""

from __future__ import annotations


class FlightError(Exception):
    """The vehicle refused or never confirmed a step; str() is one line for the user."""


class ModeRefused(FlightError):
    """The vehicle answered a mode change with a refusal (its COMMAND_ACK result)."""
