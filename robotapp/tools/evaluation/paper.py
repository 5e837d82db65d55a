"""The paper's own figures (Vasquez et al., ECMR 2017), for the reports to put beside ours.

Source: the paper's tables and figures (ECMR 2017, Vasquez et al.). It measured on its own
hospital dataset (MobilityAids Test set 1 for the detector, Test set 2 for the
framework) on a GTX TITAN X GPU; ours come from whatever data the result names.

All rates are stored as fractions 0..1 (the paper prints percentages), like the
evaluation result. Caveat: the paper's MOTP (70.60 %) is a percentage of its own
(a bounding-box overlap measure), not a distance in metres; our MOTP is a mean
position error in metres, so the two are NOT comparable and the reports say so.
"""

from __future__ import annotations

from types import MappingProxyType

from robotapp.common.classes import PERSON_CLASSES

#: Detector mean average precision @ IoU 0.5 on Test set 1 (region proposals).
DETECTOR_MAP = 0.6498
#: Detector AP per class on Test set 1, in PERSON_CLASSES order.
DETECTOR_AP = MappingProxyType(
    dict(zip(PERSON_CLASSES, (0.730, 0.896, 0.395, 0.669, 0.549), strict=True))
)
#: Detector MAP with a dense sliding window (DSW) instead of proposals.
DSW_MAP = 0.6367

#: CLEAR MOT. MOTA is a fraction; MOTP is the paper's own percentage, NOT metres.
MOTA = 0.6219
MOTP_PERCENT = 70.60
MOTP_CAVEAT = (
    "The paper's MOTP (70.60 %) is a percentage of its own, not a distance; "
    "our MOTP is a mean position error in metres. The two are not comparable."
)

#: Framework evaluation on Test set 2: raw detections, + Kalman filter, + KF and HMM.
FRAMEWORK_STAGES: tuple[str, ...] = ("raw", "kf", "kf_hmm")
FRAMEWORK_LABELS = MappingProxyType({"raw": "raw", "kf": "+KF", "kf_hmm": "+KF+HMM"})
FRAMEWORK_MAP = MappingProxyType({"raw": 0.4737, "kf": 0.4780, "kf_hmm": 0.5198})
FRAMEWORK_RECALL = MappingProxyType({"raw": 0.6477, "kf": 0.6757, "kf_hmm": 0.7333})

#: Framework MAP (KF+HMM) by maximum distance in metres; "10" is the paper's "all".
DISTANCE_KEYS: tuple[str, ...] = ("3", "4", "5", "6", "7", "10")
DISTANCE_LABELS = MappingProxyType(
    {"3": "< 3 m", "4": "< 4 m", "5": "< 5 m", "6": "< 6 m", "7": "< 7 m", "10": "all"}
)
MAP_BY_DISTANCE = MappingProxyType(
    {"3": 0.4962, "4": 0.5355, "5": 0.5481, "6": 0.5203, "7": 0.5209, "10": 0.5198}
)

#: Regions of interest classified per frame: region proposals vs dense sliding window.
ROIS_PER_FRAME = MappingProxyType({"proposals": 450, "dsw": 29_000})
#: Time to classify one frame, ms, on a GTX TITAN X GPU.
DETECTOR_MS = MappingProxyType({"proposals": 43.0, "dsw": 297.0})
DETECTOR_GPU = "GTX TITAN X"
#: Speed-up of proposals over DSW the paper reports (297 / 43, about 7x).
DSW_SPEEDUP = DETECTOR_MS["dsw"] / DETECTOR_MS["proposals"]

#: Other figures, for completeness.
GUIDANCE_RUNS_CORRECT = (13, 13)
ROBOT_LAPTOP_FPS = 15.0
