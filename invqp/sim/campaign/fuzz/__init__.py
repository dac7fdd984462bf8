"""Scene fuzzing (`invqp fuzz`, docs/reliability.md): whole scenes drawn from a seed, each
run unsupervised, plain and augmented, and every supervised run classified.

Modules, in the order a campaign uses them:

* `scene` (`draw_scene`): one scene from (seed, index, attempt), drawn part by part by
  `bodies` (q0, safety bodies), `controller` (the nominal's gains), `plant` (ideal or
  realistic, with its estimation), `obstacles` and `constraints`, on the `world` they share
  (the arm at q0, rounding as written); `scene_file` writes it as TOML;
* `campaign` (`fuzz`): the loop over the samples, run on the sweep's engines
  (`invqp.sim.campaign.executors`), and `runaway`, the diagnosis of a divergence;
* `classes` (`classify`, `counts`): what became of each supervised run;
* `journal` (`RunJournal`): the runs recorded as they finish, so a campaign resumes;
* `report` (`table`, `markdown`, `dumps`): what `invqp fuzz` prints and fuzz.json.

``python -m invqp.sim.campaign.fuzz FUZZ.json`` prints a campaign's Markdown report.
"""

from invqp.sim.campaign.fuzz.campaign import (
    DEFAULT_DURATION,
    FUZZ_FILE,
    RUNAWAY_SPEED,
    RUNS_FILE,
    fuzz,
    runaway,
)
from invqp.sim.campaign.fuzz.classes import (
    CLASSES,
    DRIVE_LIMITS,
    FAILING,
    MAX_ATTEMPTS,
    SUPERVISED,
    TOLERANCES,
    broken,
    classify,
    constraint_kinds,
    counts,
    failing,
)
from invqp.sim.campaign.fuzz.constraints import KINDS
from invqp.sim.campaign.fuzz.controller import SAFETY, peak_speed
from invqp.sim.campaign.fuzz.journal import RunJournal, code_version
from invqp.sim.campaign.fuzz.obstacles import MOTIONS, OBSTACLE_SHAPES, mesh_obj
from invqp.sim.campaign.fuzz.plant import PLANTS
from invqp.sim.campaign.fuzz.report import dumps, markdown, table
from invqp.sim.campaign.fuzz.scene import draw_scene
from invqp.sim.campaign.fuzz.scene_file import scene_toml, write_scene
from invqp.sim.campaign.fuzz.world import Draft, draw_seed

__all__ = [
    "CLASSES",
    "DEFAULT_DURATION",
    "DRIVE_LIMITS",
    "FAILING",
    "FUZZ_FILE",
    "KINDS",
    "MAX_ATTEMPTS",
    "MOTIONS",
    "OBSTACLE_SHAPES",
    "PLANTS",
    "RUNAWAY_SPEED",
    "RUNS_FILE",
    "SAFETY",
    "SUPERVISED",
    "TOLERANCES",
    "Draft",
    "RunJournal",
    "broken",
    "classify",
    "code_version",
    "constraint_kinds",
    "counts",
    "draw_scene",
    "draw_seed",
    "dumps",
    "failing",
    "fuzz",
    "markdown",
    "mesh_obj",
    "peak_speed",
    "runaway",
    "scene_toml",
    "table",
    "write_scene",
]
