"""robomem: robots learning from their own episodic memories."""

from robomem._core import __version__
from robomem.errors import RobomemError
from robomem.model import Outcome, Task, Trajectory

__all__ = ["Outcome", "RobomemError", "Task", "Trajectory", "__version__"]
