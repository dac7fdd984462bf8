"""Watch a run: offscreen frames of the plant with its safety geometry, videos and stills.

* `checks`: can this machine render (`check_rendering`), is an output name right
  (`check_output`);
* `scene`: `SceneRenderer`, an image of a plant state with the safety bodies and the
  active constraints;
* `video`: `VideoRecorder` and `SnapshotRecorder` (callbacks for
  ``invqp.simulate(..., on_cycle=...)``) and `side_by_side`.
"""

from invqp.sim.render.checks import VIDEO_SUFFIXES, check_output, check_rendering
from invqp.sim.render.scene import SceneRenderer
from invqp.sim.render.video import SnapshotRecorder, VideoRecorder, side_by_side

__all__ = [
    "VIDEO_SUFFIXES",
    "SceneRenderer",
    "SnapshotRecorder",
    "VideoRecorder",
    "check_output",
    "check_rendering",
    "side_by_side",
]
