"""Former name of :mod:`agents.demo` (``run_story`` is :func:`agents.demo.run_demo`)."""

from __future__ import annotations

from agents.demo import PRETRAINED, pretrained_agent_path, run_demo
from agents.demo import DemoResult as StoryResult

__all__ = ["PRETRAINED", "StoryResult", "pretrained_agent_path", "run_story"]

#: :func:`agents.demo.run_demo` under its former name.
run_story = run_demo
