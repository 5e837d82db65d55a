"""Shared vocabulary every layer may import: the data types, the coordinate frames and
their geometry, the class list, option declarations (it imports nothing of the project)."""
