"""Hardware abstraction: device interfaces, their data types, real drivers and fakes.

Of ``robotapp`` only :mod:`robotapp.common` (data types, options, the rate-limited
logger) and, for the simulated world in :mod:`robotapp.drivers.sim`, :mod:`robotapp.world` are
imported here; never perception, runtime, tools, cli or ``behaviors``. Each device
lives in its own module or folder with a small config dataclass and one class
implementing an interface from :mod:`robotapp.drivers.camera`,
:mod:`robotapp.drivers.base` or :mod:`robotapp.drivers.speaker`;
:mod:`robotapp.drivers.factory` builds the configured one. Every base
writes its ``trace`` through :mod:`robotapp.drivers.velocity_trace`.
"""
