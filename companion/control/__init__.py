"""Reconfiguration and feedback control on the remaining motors."""

from .controller import CascadeController, ControlInput, ControlOutput, Strategy
from .strategies import STRATEGY_CHOICES, plan

__all__ = ["CascadeController", "ControlInput", "ControlOutput", "Strategy", "STRATEGY_CHOICES",
           "plan"]
