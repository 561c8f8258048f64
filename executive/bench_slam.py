"""Bench entries for map building (placeholder)."""
