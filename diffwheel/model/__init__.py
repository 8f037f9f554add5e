"""The model: its inputs and the registry of every named quantity, the soil laws, the rim
stresses, the contact solve, rolling, steering, the indices and `evaluate`. It never
prints, parses or writes files; it imports only `runtime`.

Its public names are diffwheel's (`diffwheel/__init__.pyi`). The names below are the
internal API of the layers above that build on the registry (`diffwheel.optim`): a
`Quantity` of their own (`quantity`, `quantities`), its unit as tables show it
(`display_unit`), and the conversions of an input's value between the user's units and
the model's (`to_model`, `from_model`); and for the climbable slope's joint solve of the
entry angle and the slope, the rim integrals (`rim_integrals`), the bulldozing resistance
(`bulldozing_resistance`) and the bounds of ln θf the contact solve keeps
(`LOG_ENTRY_ANGLE_BOUNDS`). Each is imported from its module on first use.
"""

import lazy_loader

__getattr__, __dir__, __all__ = lazy_loader.attach(__name__, submod_attrs={
    "_registry": ["DIMENSIONLESS", "display_unit", "quantities", "quantity"],
    "_params": ["from_model", "to_model"],
    "_contact": ["LOG_ENTRY_ANGLE_BOUNDS", "rim_integrals"],
    "_rolling": ["bulldozing_resistance"],
})
