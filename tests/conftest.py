import os
import sys

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
# the independent physics reference (tests/reference.py) for the tests in every subfolder
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

# Property-based tests: the same examples on every run by default (a CI result does not
# depend on luck); HYPOTHESIS_PROFILE=explore draws new ones, to look for new failures.
from hypothesis import settings

settings.register_profile("repeatable", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))
