"""Write ``shelf.json`` and ``shelf.yaml``: the simulator's shelf workcell as scene files.

The workcell is scene 0 of the planning benchmark's problems (``make_scene("shelf",
numpy.random.default_rng([2026, 0]))``): the table, the shelf's four boards and the three
objects in it, in the robot's base frame (``panda_link0``). The two files hold the same
data. Needs the ``sim`` extra::

    python examples/scenes/make_shelf.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from robomem.plan.scene import Scene
from robomem.sim import make_scene

HERE = Path(__file__).resolve().parent
YAML_HEADER = """\
# The simulator's shelf workcell (scene 0 of the planning benchmark, problem seed 2026):
# the table, the shelf's four boards and three objects, in the robot's base frame.
# The same data as shelf.json; written by make_shelf.py. Sizes and positions in metres,
# orientations unit quaternions (x, y, z, w).
"""


def main() -> None:
    """Write the files beside this script."""
    scene = Scene.from_sim(make_scene("shelf", np.random.default_rng([2026, 0])))
    data = scene.to_dict(HERE)
    rows = ",\n".join(f"    {json.dumps(ob)}" for ob in data["obstacles"])
    text = f'{{\n  "frame": {json.dumps(data["frame"])},\n  "obstacles": [\n{rows}\n  ]\n}}\n'
    (HERE / "shelf.json").write_text(text, encoding="utf-8")
    body = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    (HERE / "shelf.yaml").write_text(YAML_HEADER + body, encoding="utf-8")


if __name__ == "__main__":
    main()
