"""Figures. Nothing below this package imports it."""
