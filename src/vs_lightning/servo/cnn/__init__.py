"""The CNN controller as one pipeline (:mod:`vs_lightning.servo.cnn.controller`), its stages
(:mod:`~vs_lightning.servo.cnn.network`, :mod:`~vs_lightning.servo.cnn.keyframes`,
:mod:`~vs_lightning.servo.cnn.tracking`; the solve and the refinement in ``vs_lightning.models``)
and its settings (:mod:`~vs_lightning.servo.cnn.settings`)."""
from vs_lightning.servo.cnn.controller import CNNController, CNNPose
from vs_lightning.servo.cnn.settings import CNNSettings, cnn_settings

__all__ = ["CNNController", "CNNPose", "CNNSettings", "cnn_settings"]
