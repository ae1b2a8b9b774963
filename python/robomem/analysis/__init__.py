"""Learning more from memories: analyses over what the task logs recorded.

Each analysis is a module of its own, imported on use (nothing is imported here):
:mod:`robomem.analysis.locations` (where objects are likely to be: sightings, stays,
search areas, companions, search suggestions).
"""
