"""Festo Robotino bases: the REST API driver and the I/O-board serial driver
(docs/robotino.md; docs/hardware.md)."""
