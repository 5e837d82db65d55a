"""The operator view: what the robot sees and decides, drawn frame by frame (docs/view.md).

:mod:`~robotapp.view.frame` holds the contract (:class:`~robotapp.view.frame.ViewFrame`)
and the event timeline, :mod:`~robotapp.view.draw` draws one frame (OpenCV),
:mod:`~robotapp.view.video` writes H.264 through imageio-ffmpeg and
:mod:`~robotapp.tools.replay` runs a recording through the pipeline into a video
(``robotapp view``). The running app's live view and video are in
:mod:`~robotapp.view.live` and :mod:`~robotapp.view.recorder` (``[view]``:
:mod:`~robotapp.view.config`); the live view's topics, frame ids and camera messages in
:mod:`~robotapp.view.topics`, its MCAP file (``[view] mcap``) in
:mod:`~robotapp.view.mcap_file`. OpenCV, imageio, imageio-ffmpeg and foxglove-sdk come with
the optional extra ``view`` (``pip install 'robotapp[view]'``).
"""
