"""Pure physics of the double-chamber pneumatic absorber: parameters and row layouts, gas, flow, forces, sub-steps,
the physical guard and the compiled kernel (one module each; docs/physics.md has the map)."""

from .params import AbsorberParams

__all__ = ["AbsorberParams"]
