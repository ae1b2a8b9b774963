"""The terms the outcome analyses share: labels, defaults and parameter types.

``NONE`` labels the episodes that did not move (reach below :data:`MIN_REACH`),
``NOISE`` the motions in no cluster; :data:`ORIENTATION_SCALE` is ``ℓ`` of
``shape="pose"``. Both are defined in ``docs/outcomes.md`` ("Motions and their
outcomes").
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

#: Metres: an episode whose reach (largest distance from its first point) is below this
#: did not move.
MIN_REACH = 0.02

#: Metres: how much a rotation weighs against a displacement in ``shape="pose"``.
ORIENTATION_SCALE = 0.5

#: The label of the episodes that did not move, and of HDBSCAN's noise.
NONE = "none"
NOISE = "noise"

Shape = Literal["pose", "positions"]
Clusterer = Literal["hdbscan", "dbscan"]
Verdict = Literal["below", "above", "within"]
