"""robomem._quaternion: the one quaternion product of the simulator, scenes and planner."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robomem._quaternion import quat_mul


def test_the_units_multiply_as_hamilton_said() -> None:
    # (x, y, z, w): i j = k, j k = i, k i = j, j i = -k, i i = -1
    i, j, k, one = (1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0, 0, 0, 1)
    assert quat_mul(i, j) == k
    assert quat_mul(j, k) == i
    assert quat_mul(k, i) == j
    assert quat_mul(j, i) == (0.0, 0.0, -1.0, 0.0)
    assert quat_mul(i, i) == (0.0, 0.0, 0.0, -1.0)
    assert quat_mul(one, (0.1, 0.2, 0.3, 0.4)) == pytest.approx((0.1, 0.2, 0.3, 0.4))


def test_the_product_composes_rotations() -> None:
    rng = np.random.default_rng(3)
    for a, b in rng.normal(size=(50, 2, 4)):
        a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
        product = np.array(quat_mul(tuple(a), tuple(b)))
        # rotating by a b is rotating by b, then by a (scipy's matrices, independently)
        expected = Rotation.from_quat(a).as_matrix() @ Rotation.from_quat(b).as_matrix()
        np.testing.assert_allclose(Rotation.from_quat(product).as_matrix(), expected, atol=1e-12)
        assert np.linalg.norm(product) == pytest.approx(1.0)


def test_arrays_multiply_row_by_row() -> None:
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=(2, 20, 4))
    rows = np.column_stack(quat_mul(a.T, b.T))
    assert rows.shape == (20, 4)
    for k in range(20):
        assert tuple(rows[k]) == quat_mul(tuple(a[k]), tuple(b[k]))  # the same arithmetic


def test_the_modules_use_the_one_product() -> None:
    from robomem.plan.memory import paths as memory
    from robomem.plan.scene import poses as scene

    assert memory.quat_mul is quat_mul and scene.quat_mul is quat_mul
    assert not hasattr(memory, "_qmul") and not hasattr(scene, "_quat_mul")
    pytest.importorskip("pybullet")
    from robomem.sim import poses as world
    from robomem.sim.experiment import motion as experiment

    assert world.quat_mul is quat_mul and experiment.quat_mul is quat_mul
    assert not hasattr(world, "_quat_mul") and not hasattr(experiment, "_qmul")
