"""Planning from memory: from remembered motions to an executable joint trajectory.

``timing``: post-processing shared by every planner (collision-checked shortcutting,
time-optimal time parameterisation under the robot's joint limits); ``scene``: a
collision checker for a URDF robot among obstacles of a scene file; ``memory``: the
memory planner.
"""
