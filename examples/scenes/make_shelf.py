"""Write ``shelf.json``: the simulator's shelf workcell as a scene file.

The workcell is scene 0 of the planning benchmark's problems (``make_scene("shelf",
numpy.random.default_rng([2026, 0]))``): the table, the shelf's four boards and the three
objects in it, in the robot's base frame (``panda_link0``). Needs the ``sim`` extra::

    python examples/scenes/make_shelf.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from robomem.plan.scene import Scene
from robomem.sim import make_scene

HERE = Path(__file__).resolve().parent


def main() -> None:
    """Write the file beside this script."""
    scene = Scene.from_sim(make_scene("shelf", np.random.default_rng([2026, 0])))
    data = scene.to_dict(HERE)
    rows = ",\n".join(f"    {json.dumps(ob)}" for ob in data["obstacles"])
    text = f'{{\n  "frame": {json.dumps(data["frame"])},\n  "obstacles": [\n{rows}\n  ]\n}}\n'
    (HERE / "shelf.json").write_text(text, encoding="utf-8")


if __name__ == "__main__":
    main()
