"""Former home of the step; kept so that scripts importing from here keep working.

The step is now split by concern: :mod:`rover_sim.actuation` (schedules, commands, joint rows),
:mod:`rover_sim.step` (the compiled KKT solve, configuration update and the fused step) and
:mod:`rover_sim.simulator` (the constant :class:`Simulator` and its :class:`SimData`).
"""
from .actuation import KINDS, JointCommand, Schedule  # noqa: F401
from .simulator import SimData, SimulationDiverged, Simulator, StepResult  # noqa: F401
