"""robotapp: people and mobility-aid perception and guidance for a hospital Robotino.

Rooms (docs/architecture.md; tests/test_layers.py keeps them): the command line
(``robotapp.cli``), the runtime (``robotapp.runtime``: config, composition, loops, the
motion governor) apart from the tools (``robotapp.tools``: datasets, evaluation,
training, benchmarks), the operator view (``robotapp.view``), behaviours
(``behaviors/``), perception (``robotapp.perception``: detection and tracking), the
simulated world (``robotapp.world``), the hardware abstraction (``drivers/``) and the
shared vocabulary (``robotapp.common``).

Importing the package limits OpenBLAS (numpy's BLAS) to one thread unless
``OPENBLAS_NUM_THREADS`` is already set: our matrices are tiny (N x 3 points times a
3 x 3 rotation), and OpenBLAS's idle worker threads spin-wait after every call. On the
2-core robot laptop that spinning took a whole core from onnxruntime and the renderer
(measured: the simulated world's render cost 38 ms of CPU per 20 ms frame with the
default, 20 ms with one thread; a 60 s guidance scenario simulated in 38 s instead of
26 s). It has to be set before numpy is first imported, hence here.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__version__ = "0.1.0"
