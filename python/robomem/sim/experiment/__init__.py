"""Experiments: many simulated episodes in one run, logged as a CRAM/ROS robot logs them.

The modules, bottom to top:

``motion``
    The motion log: an episode's phases as /tf messages (the moving edges at every tick, a
    complete dump once a second), the robot's dynamic and fixed edges.
``tasks``
    The task log of an episode: the BaseMovement, the GRASP with its perception, failure
    handling and arm movements, a household's other perceptions; CRAM-style ids.
``truth``
    What ``truth.json`` holds of an episode (and of a household's episode).
``single``
    One experiment: :func:`simulate_experiment` and the folder it writes (the files are
    described in that module's docstring).
``parallel``
    Many experiments in parallel, one a process: :func:`simulate` and the summary
    ``truth.json``.
"""

from robomem.sim.experiment.motion import BASE_FRAME as BASE_FRAME
from robomem.sim.experiment.motion import FIXED_TOLERANCE as FIXED_TOLERANCE
from robomem.sim.experiment.motion import NS as NS
from robomem.sim.experiment.motion import WORLD_FRAME as WORLD_FRAME
from robomem.sim.experiment.parallel import simulate
from robomem.sim.experiment.single import EPOCH_S as EPOCH_S
from robomem.sim.experiment.single import HOUSEHOLD_SCENE as HOUSEHOLD_SCENE
from robomem.sim.experiment.single import ExperimentResult, simulate_experiment

__all__ = ["ExperimentResult", "simulate", "simulate_experiment"]
