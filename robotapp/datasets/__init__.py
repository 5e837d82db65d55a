"""Dataset and recording tools."""
