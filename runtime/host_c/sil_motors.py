"""Former home of the voltage-output SIL loop: ``SilMotorLoop`` is now ``sbtwr.host_c.sil``'s
(the one SIL loop, with the output stage and the plant with motors as optional stages)."""

from __future__ import annotations

from .sil import SilMotorLoop

__all__ = ["SilMotorLoop"]
