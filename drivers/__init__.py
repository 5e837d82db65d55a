"""Hardware abstraction: device interfaces, their data types, real drivers and fakes.

Nothing here imports ``robotapp`` or ``behaviors``. Each device lives in its own
module or folder with a small config dataclass and one class implementing an
interface from :mod:`drivers.camera`, :mod:`drivers.base` or :mod:`drivers.speaker`;
:mod:`drivers.factory` builds the configured one.
"""
