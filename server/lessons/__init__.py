"""Lessons: guided, checked exercises as data files (one per lesson, in this folder and ``PM1R_LESSONS_DIR``).

``model`` is the schema, ``goal`` checks a goal on a run's results, ``library`` loads the files and runs a
lesson's start or solution.
"""

from .goal import WINDOW_SIGNALS, Checked, LaneFacts, evaluate, lane_facts
from .library import Library, Refused, check_result, load, parse, simulate
from .model import Condition, Goal, Lesson, Step

__all__ = ["WINDOW_SIGNALS", "Checked", "Condition", "Goal", "LaneFacts", "Lesson", "Library", "Refused", "Step",
           "check_result", "evaluate", "lane_facts", "load", "parse", "simulate"]
