"""Bulk / surface / isolated labels: a re-export of the solver's classifier.

There is one classifier, :func:`sim.classify.classify_particles` (its module
docstring gives the rules and the defaults); ``mistviz`` uses it for
snapshots that carry no labels, so a picture of another solver's particles is
labelled exactly as this toolkit's solver labels its own.
"""

from sim.classify import ClassifyParams, classify_particles

classify = classify_particles

__all__ = ["classify", "classify_particles", "ClassifyParams"]
