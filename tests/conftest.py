import os
import sys

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
# the independent physics reference (tests/reference.py) for the tests in every subfolder
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
