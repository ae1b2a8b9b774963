"""The transform buffer against an independent composition with scipy's rotations."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from robomem._core import TransformBuffer, TransformRecords
from robomem.errors import (
    ConnectivityError,
    CycleError,
    ExtrapolationError,
    TimeOrderError,
    UnknownFrameError,
    UsageError,
)

NS = 1_000_000_000


def records(rows, source="test"):
    """rows: (parent, child, stamp_ns, xyz, quat_xyzw, static)."""
    n = len(rows)
    return TransformRecords(
        source,
        np.array([r[2] for r in rows], dtype=np.int64),
        [r[0] for r in rows],
        [r[1] for r in rows],
        np.array([r[3] for r in rows], dtype=np.float64).reshape(n, 3),
        np.array([r[4] for r in rows], dtype=np.float64).reshape(n, 4),
        np.array([r[5] for r in rows], dtype=bool),
        [f"row {k}" for k in range(n)],
    )


def buffer_of(rows):
    b = TransformBuffer()
    b.extend(records(rows))
    return b


def matrix(xyz, quat):
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(quat).as_matrix()
    m[:3, 3] = xyz
    return m


def same_rotation(q1, q2, tol=1e-12):
    return min(np.abs(q1 - q2).max(), np.abs(q1 + q2).max()) <= tol


unit_quats = (
    st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4)
    .filter(lambda v: np.linalg.norm(v) > 0.1)
    .map(lambda v: np.array(v) / np.linalg.norm(v))
)
vectors = st.lists(st.floats(-3, 3, allow_nan=False), min_size=3, max_size=3)


@st.composite
def trees(draw):
    """A random tree of static edges: frame k's parent is one of frames 0..k-1."""
    n = draw(st.integers(2, 8))
    parents = [draw(st.integers(0, k - 1)) for k in range(1, n)]
    edges = [(f"f{p}", f"f{k + 1}", draw(vectors), draw(unit_quats)) for k, p in enumerate(parents)]
    return n, edges


@settings(max_examples=60, deadline=None)
@given(trees(), st.data())
def test_any_frame_in_any_frame_equals_matrix_composition(tree, data):
    n, edges = tree
    b = buffer_of([(p, c, 0, xyz, q, True) for p, c, xyz, q in edges])
    # Independent: each frame's pose in the root f0 as a product of 4x4 matrices.
    to_root = {"f0": np.eye(4)}
    for p, c, xyz, q in edges:  # parents come before children
        to_root[c] = to_root[p] @ matrix(xyz, q)
    a = f"f{data.draw(st.integers(0, n - 1))}"
    r = f"f{data.draw(st.integers(0, n - 1))}"
    expected = np.linalg.inv(to_root[r]) @ to_root[a]
    got = b.lookup(a, r, 0.0)
    np.testing.assert_allclose(got[:3], expected[:3, 3], atol=1e-9)
    np.testing.assert_allclose(Rotation.from_quat(got[3:]).as_matrix(), expected[:3, :3], atol=1e-9)


def test_interpolation_is_lerp_and_slerp():
    q0 = Rotation.from_euler("xyz", [0.1, -0.4, 0.9]).as_quat()
    q1 = Rotation.from_euler("xyz", [0.5, 0.2, -0.3]).as_quat()
    b = buffer_of(
        [
            ("w", "x", 10 * NS, [0, 0, 0], q0, False),
            ("w", "x", 12 * NS, [2, -4, 1], q1, False),
        ]
    )
    times = np.array([10.0, 10.5, 11.0, 11.75, 12.0])
    poses = b.lookup_many("x", "w", times)
    alpha = (times - 10.0) / 2.0
    np.testing.assert_allclose(poses[:, :3], alpha[:, None] * np.array([2, -4, 1]), atol=1e-12)
    reference = Slerp([0.0, 1.0], Rotation.from_quat([q0, q1]))(alpha).as_quat()
    for got, want in zip(poses[:, 3:], reference, strict=True):
        assert same_rotation(got, want, 1e-12)


def test_leading_slash_names_the_same_frame():
    b = buffer_of([("/odom", "/base", 0, [1, 2, 3], [0, 0, 0, 1], True)])
    assert b.frames == ["odom", "base"]
    np.testing.assert_array_equal(b.lookup("/base", "odom", 5.0)[:3], [1, 2, 3])


def test_static_edges_hold_at_all_times_and_dynamic_ones_do_not():
    b = buffer_of(
        [
            ("w", "base", 1 * NS, [1, 0, 0], [0, 0, 0, 1], False),
            ("w", "base", 2 * NS, [2, 0, 0], [0, 0, 0, 1], False),
            ("base", "cam", 0, [0, 0, 1], [0, 0, 0, 1], True),
        ]
    )
    np.testing.assert_allclose(b.lookup("cam", "w", 1.5)[:3], [1.5, 0, 1])
    np.testing.assert_allclose(b.lookup("cam", "base", 1e6)[:3], [0, 0, 1])
    with pytest.raises(ExtrapolationError, match=r"'cam' in 'w' at t = 2\.500000.*w → base"):
        b.lookup("cam", "w", 2.5)
    np.testing.assert_allclose(b.lookup("cam", "w", 2.5, hold=1.0)[:3], [2, 0, 1])
    with pytest.raises(ExtrapolationError, match="into the past"):
        b.lookup("cam", "w", 0.5, hold=10.0)
    assert b.time_range() == (1.0, 2.0)


def test_errors_name_frames_and_time():
    b = buffer_of(
        [
            ("map", "odom", 0, [0, 0, 0], [0, 0, 0, 1], True),
            ("world", "table", 0, [0, 0, 0], [0, 0, 0, 1], True),
        ]
    )
    with pytest.raises(UnknownFrameError, match="unknown frame 'base_lnk'.*map, odom, table"):
        b.lookup("base_lnk", "map", 0.0)
    with pytest.raises(ConnectivityError, match="'odom' and 'table' are not connected"):
        b.lookup("odom", "table", 0.0)


def test_cycle_is_reported_not_looped():
    b = buffer_of(
        [
            ("a", "b", 0, [0, 0, 0], [0, 0, 0, 1], True),
            ("b", "c", 0, [0, 0, 0], [0, 0, 0, 1], True),
            ("c", "a", 0, [0, 0, 0], [0, 0, 0, 1], True),
        ]
    )
    with pytest.raises(CycleError, match="cycle"):
        b.lookup("a", "b", 0.0)


def test_time_running_backwards_is_detected_and_skippable():
    rows = [
        ("w", "x", 3 * NS, [0, 0, 0], [0, 0, 0, 1], False),
        ("w", "x", 2 * NS, [0, 0, 0], [0, 0, 0, 1], False),
        ("w", "x", 2 * NS + 1, [0, 0, 0], [0, 0, 0, 1], False),
        ("w", "x", 4 * NS, [0, 0, 0], [0, 0, 0, 1], False),
        ("w", "x", 4 * NS, [0, 0, 0], [0, 0, 0, 1], False),
    ]
    with pytest.raises(TimeOrderError, match=r"test, row 1: time runs backwards on edge w → x"):
        TransformBuffer().extend(records(rows))
    b = TransformBuffer()
    skipped = b.extend(records(rows), on_error="skip")
    assert skipped == {
        "duplicate stamp": (1, "test, row 4"),
        "out-of-order stamp": (2, "test, row 1"),
    }
    assert len(b) == 2


def test_a_frame_keeps_one_parent():
    from robomem.errors import RecordError

    rows = [
        ("a", "x", 0, [0, 0, 0], [0, 0, 0, 1], False),
        ("b", "x", 1, [0, 0, 0], [0, 0, 0, 1], False),
    ]
    with pytest.raises(RecordError, match="frame 'x' is given parent 'b'.*was 'a'"):
        TransformBuffer().extend(records(rows))


def test_memory_per_transform_is_under_100_bytes():
    n = 100_000
    stamps = np.arange(n, dtype=np.int64) * 1_000_000
    recs = TransformRecords(
        "m",
        stamps,
        ["w"] * n,
        ["x"] * n,
        np.zeros((n, 3)),
        np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
        np.zeros(n, dtype=bool),
        [""] * n,
    )
    b = TransformBuffer()
    b.extend(recs)
    assert len(b) == n
    assert b.memory_bytes() / n <= 100


def test_bad_arguments_are_usage_errors():
    b = buffer_of([("w", "x", 0, [0, 0, 0], [0, 0, 0, 1], False)])
    with pytest.raises(UsageError):
        b.lookup("x", "w", float("nan"))
    with pytest.raises(UsageError):
        b.lookup("x", "w", 0.0, hold=-1.0)
    with pytest.raises(UsageError, match="on_error"):
        b.extend(records([]), on_error="ignore")
