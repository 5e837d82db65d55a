"""Festo Robotino bases: the REST API driver and the I/O-board serial driver
(../shared/specs/robotino.md; docs/hardware.md)."""
