"""Stage plots: MVR scenes with their GDTF fixtures rendered with quadspot (issue 12)."""
