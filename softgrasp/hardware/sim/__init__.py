"""Simulated hardware: a renderer for the omnidirectional camera, an arm, a hand."""
