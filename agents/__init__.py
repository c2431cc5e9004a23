"""Controllers, RL agents and the evaluation harness for stick-slip suppression."""
