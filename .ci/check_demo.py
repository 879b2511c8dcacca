"""CI check of `iamp demo --quick --out DIR --json FILE` (the README's main job, run
outside pytest to keep the test run short): the 1x4 row beside the paper's, no compile in
the loop, every output file written, and the video written or its skip explained."""

import json
import math
import pathlib
import sys

res = json.load(open(sys.argv[1]))
folder = pathlib.Path(sys.argv[2])
row = res["scenario"]
assert row["name"] == "1x4" and row["paper"]["smooth_pred"] == 1.08, row["name"]
for arm in ("pred", "nopred", "blind"):
    assert row[arm]["compiles"]["mean"] == 0, (arm, "compiled in the loop")
assert math.isfinite(row["pred"]["plan_ms_p50"]["mean"]), "the prediction arm never planned"
for name in ("results.json", "prediction.png", "bound.png", "accelerations.png"):
    assert (folder / name).stat().st_size > 0, name
assert res["video"] == "episode.gif" or res["video"].startswith("skipped: "), res["video"]
print(f"demo check ok: video {res['video']}")
