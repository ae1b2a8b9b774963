"""Typed stubs of the Rust extension ``robomem._core`` (checked by mypy.stubtest)."""

from typing import final

import numpy as np
import numpy.typing as npt

__all__ = [
    "KinematicChain",
    "TransformBuffer",
    "TransformRecords",
    "__version__",
    "cdist_dtw",
    "cdist_dtw_scalar",
    "curve",
    "dba",
    "dtw_distance",
    "dtw_lower_bounds",
    "dtw_neighbor_rows",
    "dtw_neighbors",
    "dtw_path",
    "read_tfjson",
    "recall_blend",
    "recall_rank",
    "ros_path_message",
]

__version__: str

@final
class TransformRecords:
    """Transforms read from one source, column by column, in stream order.

    Stamps are integer nanoseconds (header stamps, never recording time). Frame
    names are stored without a leading '/'.
    """

    def __new__(
        cls,
        source: str,
        stamps: npt.NDArray[np.int64],
        parents: list[str],
        children: list[str],
        translations: npt.NDArray[np.float64],
        rotations: npt.NDArray[np.float64],
        is_static: npt.NDArray[np.bool_],
        locations: list[str],
        *,
        on_error: str = "raise",
        skipped: dict[str, tuple[int, str]] | None = None,
    ) -> TransformRecords: ...
    @property
    def source(self) -> str: ...
    @property
    def stamps(self) -> npt.NDArray[np.int64]: ...
    @property
    def parents(self) -> list[str]: ...
    @property
    def children(self) -> list[str]: ...
    @property
    def translations(self) -> npt.NDArray[np.float64]: ...
    @property
    def rotations(self) -> npt.NDArray[np.float64]: ...
    @property
    def is_static(self) -> npt.NDArray[np.bool_]: ...
    @property
    def skipped(self) -> dict[str, tuple[int, str]]: ...
    def __len__(self) -> int: ...

def read_tfjson(path: str, *, on_error: str = "raise") -> TransformRecords: ...

@final
class TransformBuffer:
    """A time-indexed tree of transforms."""

    def __new__(cls) -> TransformBuffer: ...
    def extend(
        self, records: TransformRecords, *, on_error: str = "raise"
    ) -> dict[str, tuple[int, str]]: ...
    def __len__(self) -> int: ...
    @property
    def frames(self) -> list[str]: ...
    def parent(self, frame: str) -> str | None: ...
    def is_static(self, frame: str) -> bool: ...
    def time_range(self) -> tuple[float, float] | None: ...
    def memory_bytes(self) -> int: ...
    def chain(self, frame: str, reference: str) -> list[tuple[str, str]]: ...
    def lookup(
        self, frame: str, reference: str, time: float, *, hold: float = 0.0
    ) -> npt.NDArray[np.float64]: ...
    def lookup_many(
        self, frame: str, reference: str, times: npt.NDArray[np.float64], *, hold: float = 0.0
    ) -> npt.NDArray[np.float64]: ...
    def lookup_many_ns(
        self, frame: str, reference: str, stamps: npt.NDArray[np.int64], *, hold: float = 0.0
    ) -> npt.NDArray[np.float64]: ...
    def chain_stamps(
        self, frame: str, reference: str, start_ns: int, end_ns: int
    ) -> npt.NDArray[np.int64]: ...

# --- DTW (crates/robomem-py/src/dtw.rs); series are C-contiguous float64 (len, dim) ---

def dtw_distance(
    x: npt.NDArray[np.float64],
    y: npt.NDArray[np.float64],
    *,
    band: int | None = None,
    weights: list[float] | None = None,
    squared: bool = False,
) -> float: ...
def dtw_path(
    x: npt.NDArray[np.float64],
    y: npt.NDArray[np.float64],
    *,
    band: int | None = None,
    weights: list[float] | None = None,
    squared: bool = False,
) -> tuple[list[tuple[int, int]], float]: ...
def dtw_lower_bounds(
    x: npt.NDArray[np.float64],
    y: npt.NDArray[np.float64],
    *,
    band: int | None = None,
    weights: list[float] | None = None,
) -> tuple[float, float, float]: ...
def cdist_dtw(
    xs: list[npt.NDArray[np.float64]],
    ys: list[npt.NDArray[np.float64]] | None = None,
    *,
    band: int | None = None,
    weights: list[float] | None = None,
    squared: bool = False,
    threads: int = 0,
    precision: str = "f64",
) -> npt.NDArray[np.float64]: ...
def cdist_dtw_scalar(
    xs: list[npt.NDArray[np.float64]],
    ys: list[npt.NDArray[np.float64]] | None = None,
    *,
    band: int | None = None,
    weights: list[float] | None = None,
    squared: bool = False,
    threads: int = 0,
) -> npt.NDArray[np.float64]: ...
def dtw_neighbors(
    xs: list[npt.NDArray[np.float64]],
    eps: float,
    *,
    band: int | None = None,
    weights: list[float] | None = None,
    squared: bool = False,
    threads: int = 0,
    symmetric: bool = True,
) -> tuple[
    npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64], dict[str, int]
]: ...
def dtw_neighbor_rows(
    xs: list[npt.NDArray[np.float64]],
    eps: float,
    lo: int,
    hi: int,
    *,
    band: int | None = None,
    weights: list[float] | None = None,
    squared: bool = False,
    threads: int = 0,
    symmetric: bool = True,
) -> tuple[
    npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64], dict[str, int]
]: ...

# --- DTW barycenter averaging (crates/robomem-py/src/average.rs) ---

def dba(
    members: list[npt.NDArray[np.float64]],
    init: npt.NDArray[np.float64],
    *,
    weights: npt.NDArray[np.float64] | list[float] | None = None,
    band: int | None = None,
    dim_weights: list[float] | None = None,
    max_iter: int = 30,
    tol: float = 1e-5,
    anchor_start: list[float] | None = None,
    anchor_end: list[float] | None = None,
    n_jobs: int = 0,
) -> tuple[
    npt.NDArray[np.float64], npt.NDArray[np.float64], int, bool, list[npt.NDArray[np.int64]]
]: ...
def curve(
    members: list[npt.NDArray[np.float64]],
    init: npt.NDArray[np.float64],
    *,
    weights: npt.NDArray[np.float64] | list[float] | None = None,
    band: int | None = None,
    dim_weights: list[float] | None = None,
    max_iter: int = 8,
    tol: float = 3e-3,
    step: float = 0.1,
    membrane_tries: int = 12,
    n_jobs: int = 0,
) -> tuple[
    npt.NDArray[np.float64],
    npt.NDArray[np.float64],
    npt.NDArray[np.float64],
    int,
    bool,
    list[npt.NDArray[np.int64]],
]: ...

# --- Recall (crates/robomem-py/src/recall.rs) ---

def recall_rank(
    delta: npt.NDArray[np.float64],
    ids: npt.NDArray[np.int64],
    points: npt.NDArray[np.float64],
    start: tuple[float, float, float],
    goal: tuple[float, float, float],
    given: float,
    eps: float,
    limit: int,
) -> list[tuple[int, float, float, float, float, float]]: ...
def recall_blend(
    points: npt.NDArray[np.float64],
    original: npt.NDArray[np.float64],
    start: tuple[float, float, float],
    goal: tuple[float, float, float],
) -> tuple[npt.NDArray[np.float64], float]: ...
def ros_path_message(
    frame: str,
    now_ns: int,
    times: npt.NDArray[np.float64],
    xyz: npt.NDArray[np.float64],
    quat: npt.NDArray[np.float64],
) -> bytes: ...

# --- Serial-chain kinematics (crates/robomem-py/src/kinematics.rs) ---

@final
class KinematicChain:
    """A serial chain of joints from a base frame to a tool frame."""

    def __new__(
        cls,
        names: list[str],
        kinds: list[str],
        origins: npt.NDArray[np.float64],
        axes: npt.NDArray[np.float64],
        limits: npt.NDArray[np.float64],
        tool: npt.NDArray[np.float64],
    ) -> KinematicChain: ...
    @property
    def dof(self) -> int: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def lower(self) -> npt.NDArray[np.float64]: ...
    @property
    def upper(self) -> npt.NDArray[np.float64]: ...
    def fk(self, joints: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]: ...
    def jacobian(self, joints: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]: ...
    def solve(
        self,
        position: npt.NDArray[np.float64],
        orientation: npt.NDArray[np.float64] | None,
        seed: npt.NDArray[np.float64],
        *,
        tolerance: float,
        orientation_tolerance: float,
        orientation_weight: float,
        damping: float,
        max_iter: int,
        restarts: int,
        rng_seed: int = 0,
    ) -> tuple[npt.NDArray[np.float64], bool, float, float, int]: ...
    def solve_path(
        self,
        positions: npt.NDArray[np.float64],
        orientations: npt.NDArray[np.float64] | None,
        seed: npt.NDArray[np.float64],
        *,
        tolerance: float,
        orientation_tolerance: float,
        orientation_weight: float,
        damping: float,
        max_iter: int,
        restarts: int,
        rng_seed: int = 0,
    ) -> tuple[
        npt.NDArray[np.float64],
        npt.NDArray[np.bool_],
        npt.NDArray[np.float64],
        npt.NDArray[np.float64],
    ]: ...
