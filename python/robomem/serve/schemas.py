"""The bodies ``robomem serve`` reads and answers (pydantic), as its OpenAPI schema shows.

A request (``_Strict``: no field but those named) is checked before its route runs; the
answers' models are for the schema, the routes write their JSON themselves
(:mod:`robomem.serve.responses`).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

Finite = Annotated[float, Field(allow_inf_nan=False)]
Point = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Name = Annotated[str, Field(min_length=1, max_length=256)]
KeyText = Annotated[str, Field(max_length=256)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Error(BaseModel):
    """An error: what was wrong, in one line."""

    detail: str


class Health(BaseModel):
    status: Literal["ok"]


class Version(BaseModel):
    robomem: str
    kb_schema: int


class Key(BaseModel):
    task: str
    frame: str
    reference: str
    robot: str
    motions: int


class Summary(BaseModel):
    id: int
    task: str
    frame: str
    reference: str
    robot: str
    delta: float
    start: list[float]
    end: list[float]
    n_points: int
    n_members: int
    method: str
    success_rate: float | None
    created: str


class Motion(BaseModel):
    id: int
    task: str
    frame: str
    reference: str
    robot: str
    created: str
    sources: list[str]
    stereotype: dict[str, Any]


class Export(BaseModel):
    format: str
    version: int
    motions: list[Motion]


class Deleted(BaseModel):
    deleted: int


class RecallRequest(_Strict):
    start: Point
    goal: Point
    task: Name
    frame: Name
    reference: KeyText | None = None
    robot: KeyText | None = None
    eps_delta: Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)] = 0.05
    limit: Annotated[int, Field(ge=1, le=1000)] = 5
    rotate: bool = False


class Path3(BaseModel):
    times: list[float]
    positions: list[list[float]]
    orientations: list[list[float]] | None


class Recalled(BaseModel):
    rank: int
    id: int
    score: float
    delta: float
    delta_difference: float
    start_distance: float
    end_distance: float
    task: str
    frame: str
    reference: str
    robot: str
    method: str
    member_ids: list[str]
    success_rate: float | None
    sources: list[str]
    created: str
    path: Path3
    check: dict[str, Any] | None = None


class RecallAnswer(BaseModel):
    task: str
    frame: str
    reference: str | None
    robot: str | None
    start: list[float]
    goal: list[float]
    delta: float
    eps_delta: float
    rotate: bool
    candidates: list[Recalled]
    discarded: list[Recalled]


class PlanRequest(_Strict):
    start_joints: Annotated[list[Finite], Field(min_length=1, max_length=64)]
    goal: Annotated[list[Finite], Field(min_length=7, max_length=7)]
    task: Name = "GRASP"
    frame: Name | None = None
    fallback: Literal["rrtconnect", "none"] = "rrtconnect"


class JointTrajectoryAnswer(BaseModel):
    times: list[float]
    positions: list[list[float]]
    velocities: list[list[float]]
    accelerations: list[list[float]]
    duration: float
    interpolation: str


class PlanAnswer(BaseModel):
    source: str
    how: str
    tried: list[str]
    seconds: float
    stages: dict[str, float]
    joints: list[str]
    path: list[list[float]] | None
    trajectory: JointTrajectoryAnswer | None
    remembered: int | None


class TrajectoryIn(_Strict):
    times: Annotated[list[Finite], Field(min_length=1, max_length=1_000_000)]
    positions: Annotated[list[Point], Field(min_length=1, max_length=1_000_000)]
    orientations: (
        Annotated[
            list[Annotated[list[Finite], Field(min_length=4, max_length=4)]],
            Field(max_length=1_000_000),
        ]
        | None
    ) = None
    frame: KeyText = ""
    reference: KeyText = ""
    meta: dict[str, Any] = Field(default_factory=dict)


class TrajectoriesIn(_Strict):
    trajectories: Annotated[list[TrajectoryIn], Field(min_length=1, max_length=100_000)]


class SkippedEpisode(BaseModel):
    id: str
    why: str


class Uploaded(BaseModel):
    stored: list[str]
    skipped: list[SkippedEpisode]


class LearnRequest(_Strict):
    task: Name | None = None
    frame: Name | None = None
    reference: Name | None = None
    min_cluster_size: Annotated[int, Field(ge=2, le=100_000)] | None = None
    tolerance: Annotated[float, Field(ge=0, le=1e3, allow_inf_nan=False)] = 0.01
    noise: Literal["keep", "drop"] = "keep"


class JobStarted(BaseModel):
    job: str


class LearnedGroupAnswer(BaseModel):
    task: str
    frame: str
    reference: str
    episodes: int
    clusters: int
    noise: int
    singles: int
    stored: list[int]
    skipped: str | None
    min_cluster_size: int


class LearnAnswer(BaseModel):
    stored: list[int]
    groups: list[LearnedGroupAnswer]
    ignored: dict[str, int]
    motions: int


class JobAnswer(BaseModel):
    job: str
    state: Literal["queued", "running", "done", "failed"]
    result: LearnAnswer | None = None
    error: str | None = None
