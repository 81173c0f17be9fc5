"""Mitsuba emitter plugins of mi_quadspot: ``quadrig`` (a lighting rig of many fixtures in one emitter)."""
