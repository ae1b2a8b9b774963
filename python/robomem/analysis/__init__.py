"""Learning more from memories: analyses over what the task and motion logs recorded.

Each analysis is a module of its own, imported on use (nothing is imported here):

- :mod:`robomem.analysis.outcomes`: tasks by outcome (succeeded, recovered, failed by
  escaped failure class); every motion clustered with its success rate and Wilson
  interval; the stereotypical bad motions; failing against succeeding clusters.
- :mod:`robomem.analysis.predict`: the success model, a decision tree over the object's
  place and kind, the approach cluster and the start, cross-validated against the
  majority class, its rules in words, saved as JSON.
- :mod:`robomem.analysis.locations`: where objects are likely to be: sightings, stays,
  search areas, companions, search suggestions.
"""
