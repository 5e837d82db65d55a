"""robotapp: people and mobility-aid perception and guidance for a hospital Robotino.

Layers (each imports only those below it): composition (cli, app, config),
behaviours (``behaviors/``), perception (``robotapp.perception``), tools
(``robotapp.datasets``, later training and evaluation), hardware abstraction
(``drivers/``).
"""

__version__ = "0.1.0"
