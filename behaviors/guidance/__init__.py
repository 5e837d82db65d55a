"""``[guidance] kind = "guidance"``: the person guidance state machine.

The paper's scenario (seed, "Person Guidance Scenario"): the robot waits at its
home pose, observes an area of interest 3 m in front of it within +-20 degrees of
its heading, and once a person has stood there for 4 s and one class is more than
90 % likely, it asks the visitor to follow and drives to the stairs (pedestrians)
or to the elevator (any mobility aid) at a speed that suits the class, says how to
go on, and returns home for the next visitor.

The modules:

- :mod:`~robotapp.behaviors.guidance.config`: :class:`GuidanceConfig`, the ``[guidance]`` options
  (area, decision, goals and speeds, timing, blocked and fault, prompts, spoken texts);
- :mod:`~robotapp.behaviors.guidance.observation`: :class:`Observation`, what one estimate shows
  (pose, distances, who is in the area, clearance, the base's staleness);
- :mod:`~robotapp.behaviors.guidance.machine`: :class:`GuidanceMachine`, the python-statemachine
  ``StateMachine`` (event ``tick``; guards are the rules, ``async`` entry actions) and
  its :meth:`~GuidanceMachine.advance`, one update;
- :mod:`~robotapp.behaviors.guidance.prompt`: :class:`StepInFrontPrompt`, the prompt's timers;
- :mod:`~robotapp.behaviors.guidance.states`: groups of state names (waiting, driving);
- :mod:`~robotapp.behaviors.guidance.navigator`: :class:`NavigatorLike`, what it needs of a
  navigator (:class:`robotapp.behaviors.navigation.Navigator`);
- :mod:`~robotapp.behaviors.guidance.behavior`: :class:`GuidanceBehavior`, the
  :class:`~robotapp.behaviors.behavior.Behavior` the app awaits.

The ``now`` argument of ``update`` is the only time source (the virtual clock in
simulation). States, transitions, rules, options and events: docs/guidance.md.
"""

from robotapp.behaviors.guidance.behavior import GuidanceBehavior
from robotapp.behaviors.guidance.config import GOALS, GuidanceConfig
from robotapp.behaviors.guidance.machine import GuidanceMachine
from robotapp.behaviors.guidance.navigator import NavigatorLike, NavStepLike
from robotapp.behaviors.guidance.observation import Observation
from robotapp.behaviors.guidance.prompt import StepInFrontPrompt
from robotapp.behaviors.guidance.states import DRIVING_STATES, WAITING_STATES

__all__ = [
    "DRIVING_STATES",
    "GOALS",
    "WAITING_STATES",
    "GuidanceBehavior",
    "GuidanceConfig",
    "GuidanceMachine",
    "NavStepLike",
    "NavigatorLike",
    "Observation",
    "StepInFrontPrompt",
]
