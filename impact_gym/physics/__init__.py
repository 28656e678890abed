"""Pure physics of the double-chamber pneumatic absorber: parameters, orifice flow, the compiled kernel."""

from .params import AbsorberParams

__all__ = ["AbsorberParams"]
