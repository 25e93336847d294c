"""rerun recordings of a run: one ``.rrd`` file with a blueprint (design.md, "Outputs").

The default view, all on the ``sim_time`` timeline (one row per control tick):

- a 3D view of the walk (``world/``): the robot drawn from its URDF's shapes and posed every
  tick, left leg blue and right leg orange, level soles, the stance sole's centre of pressure
  and the ground reaction force as an arrow; the ground as one stepped surface; planned,
  re-planned and landed footholds; nominal paths light and measured paths as trails; pushes
  as arrows (``robot``, ``scene``);
- the sagittal and lateral phase portraits (``phase/``) with velocity up, the nominal and
  re-planned curves, the measured trajectory, B(ε) and R (``phase``);
- time series grouped by unit (``series/``), scaled by the walk after the first touchdown
  (``series``); the events (``events``) and the run's summary (``summary``).

Modules: ``style`` (colours), ``robot``, ``scene``, ``phase``, ``series``, ``events``,
``blueprint``, ``writer`` (:func:`record_walk`, :func:`write_recording`), ``screenshot``
(:func:`screenshot`: the default view rendered headless).
"""

from phasewalk.model.outputs import OUTPUT_NAMES
from phasewalk.recording.headless_viewer import ScreenshotError, screenshot
from phasewalk.recording.phase import PhasePortrait, portraits
from phasewalk.recording.series import INPUT_NAMES
from phasewalk.recording.writer import Replanned, Scene, record_walk, write_recording

__all__ = ["INPUT_NAMES", "OUTPUT_NAMES", "PhasePortrait", "Replanned", "Scene",
           "ScreenshotError", "portraits", "record_walk", "screenshot", "write_recording"]
