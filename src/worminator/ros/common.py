"""Errors shared by the ROS front ends (no middleware imported here)."""

from __future__ import annotations

from worminator.errors import WorminatorError


class MiddlewareUnavailable(WorminatorError):
    """The ROS client library cannot be imported or started (not installed, wrong Python)."""


class MiddlewareUnreachable(WorminatorError):
    """The ROS graph cannot be reached (no ROS master answers, or no DDS peer appeared)."""
