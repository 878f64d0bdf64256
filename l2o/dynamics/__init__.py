"""Dynamics models used inside the controller (its model of the plant)."""

from l2o.dynamics.base import Dynamics

__all__ = ["Dynamics"]
