"""CI check of `iamp demo --quick --out DIR --json FILE` (the README's main job, run
outside pytest to keep the test run short): the 1x4 row beside the paper's, no compile in
the loop, the episodes as ``EpisodeMetrics`` JSON with the paired ratio of eq. 12, every
output file written, and the video written or its skip explained."""

import json
import math
import pathlib
import sys

from iamp_jax.sim import EpisodeMetrics

res = json.load(open(sys.argv[1]))
folder = pathlib.Path(sys.argv[2])
row = res["scenario"]
assert row["name"] == "1x4" and row["paper"]["smooth_pred"] == 1.08, row["name"]
for arm in ("pred", "nopred", "blind"):
    assert row[arm]["compiles"]["mean"] == 0, (arm, "compiled in the loop")
    episodes = [EpisodeMetrics.from_json(e) for e in res["episodes"][arm]]
    assert len(episodes) == len(row["seeds"]), (arm, "one episode per seed")
    assert all(math.isfinite(e.accel_integral) for e in episodes), (arm, "accel_integral")
assert math.isfinite(row["pred"]["plan_ms_p50"]["mean"]), "the prediction arm never planned"
paired = row["paired"]["smoothness"]["nopred/pred"]
assert paired["ci95"][0] <= paired["median"] <= paired["ci95"][1], paired
for arm, ev in res["events"].items():  # the clearance plot's events agree with the metrics
    first = EpisodeMetrics.from_json(res["episodes"][arm][0])
    assert ev["contacts"] == first.contacts == len(ev["contact_s"]), (arm, ev, first.contacts)
for name in ("results.json", "prediction.png", "bound.png", "accelerations.png", "clearance.png"):
    assert (folder / name).stat().st_size > 0, name
assert res["video"] == "episode.gif" or res["video"].startswith("skipped: "), res["video"]
print(f"demo check ok: video {res['video']}")
