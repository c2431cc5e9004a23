"""Gymnasium environments of rotor-gym."""
