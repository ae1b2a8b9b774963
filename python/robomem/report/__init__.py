"""The visual report: what robomem learned from a set of episodes, in one HTML file.

:func:`build_report` reads an episode store and the motion KB that ``robomem learn``
filled from it, and writes into a folder:

- ``index.html``: one self-contained page (plotly, with plotly.js embedded inline in one
  ``<script id="plotly-js">``; the page fetches nothing when opened, from the network or
  from disk). Per group of episodes (task kind, moving frame, reference frame):

  * an interactive 3-D view of the trajectories coloured by cluster (noise grey; the
    episodes not learned from, e.g. the failed ones, dashed red), each trajectory going
    from light to dark along time, and every stored stereotype as a thick line inside
    its spread, a tube of radius ``tube_radius``;
  * the clustering: the sorted k-distance curve (with the eps chosen for DBSCAN; for
    HDBSCAN the core distances of ``min_samples = min_cluster_size``) and, for HDBSCAN,
    the single-linkage tree of mutual reachability distances it condenses;
  * a table per cluster (stored motion): members, success rate, spread, Δ, …;
  * recall examples: the stored stereotype before and after adaptation to a new start
    and goal (by default the start and end of each held-out episode that moved, with the
    DTW distance of both to what the robot did);

  and the timings of each stage.
- the same figures as PNG files (matplotlib, Agg canvas): ``1-trajectories.png``,
  ``1-clustering.png``, ``1-recall.png`` (the number is the group's), ``timings.png``;
- ``report.json``: every number the page shows, for machines.

**Clusters come from the KB.** Every stored stereotype lists its members' task ids
(``member_ids``); the report colours those episodes by the stereotype they went into.
Task ids are unique within an experiment, not across experiments, so an id is resolved
among the group's episodes preferring, in turn, the episodes of the outcome learned from,
those not yet taken by another stereotype, and the one nearest to the stereotype (DTW).
The report also recomputes the clustering exactly as :func:`robomem.learn.learn` does (the
same selection of episodes, in store order, and the same clusterer) and says whether it
agrees with the KB; it does when the KB was learned from this store with the settings
given to the report (``clusterer``, ``min_cluster_size``, ``outcome``).

**The modules**, each importing only those listed before it: ``style`` (sizes, colours,
figure helpers: the only module the analysis section shares with the rest), ``geometry``
(the tube mesh, the dendrogram's lines), ``model`` (the values), ``groups`` (what is
computed per group), ``figures`` (plotly) and ``png`` (matplotlib), ``analysis`` (the
analysis section), ``page`` (``index.html``), ``summary`` (``report.json``), ``build``
(:func:`build_report`).
"""

from robomem.report.build import build_report
from robomem.report.geometry import tube_mesh
from robomem.report.groups import held_out_tasks
from robomem.report.model import (
    ClusterRow,
    GroupReport,
    RecallRow,
    RecallTask,
    Report,
    parse_recall_task,
)
from robomem.report.style import PNG_DPI, png_size

__all__ = [
    "PNG_DPI",
    "ClusterRow",
    "GroupReport",
    "RecallRow",
    "RecallTask",
    "Report",
    "build_report",
    "held_out_tasks",
    "parse_recall_task",
    "png_size",
    "tube_mesh",
]
