"""The class list, in the project's one order (the detector's outputs, the HMM's states,
the datasets' labels, the scenario files' ``class`` values and the guidance's rules).

Index 0 of :data:`CLASSES` is background; a class's index is its id in the model and the
tracking parameters, so the order never changes.
"""

from __future__ import annotations

#: Every class the detector scores: background first, then the five person classes.
CLASSES: tuple[str, ...] = (
    "background",
    "pedestrian",
    "wheelchair",
    "push_wheelchair",
    "crutches",
    "walker",
)

#: The five person classes (everything but background); index + 1 = the class id.
PERSON_CLASSES: tuple[str, ...] = CLASSES[1:]
