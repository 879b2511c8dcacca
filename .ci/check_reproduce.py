"""CI smoke check of `iamp reproduce ... --quick --json FILE`: every row ran both arms and the
straight-line baseline ("blind"), with finite figures, no compile inside the loop, no
robot-human contact with prediction at delta = 0.99, its episodes as ``EpisodeMetrics``
JSON for the seeds it records, and the paired per-seed ratios with their CIs."""

import json
import math
import sys

from iamp_jax.sim import PAIRED, EpisodeMetrics

rows = json.load(open(sys.argv[1]))
expected = int(sys.argv[2])
assert len(rows) == expected, f"{len(rows)} rows, expected {expected}"
for row in rows:
    seeds = row["seeds"]
    assert isinstance(seeds, list) and seeds, (row["name"], "the seeds are recorded", seeds)
    for arm in ("pred", "nopred", "blind"):
        m = row[arm]
        for key in ("smoothness", "accel_integral", "completion_s", "plan_ms_p50"):
            assert math.isfinite(m[key]["mean"]), (row["name"], arm, key, m[key])
        assert 0 < m["top1_share"]["mean"] <= 1, (row["name"], arm, m["top1_share"])
        assert m["compiles"]["mean"] == 0, (row["name"], arm, "compiled in the loop")
        episodes = [EpisodeMetrics.from_json(e) for e in row["episodes"][arm]]
        assert len(episodes) == len(seeds), (row["name"], arm, "one episode per seed")
    for name in PAIRED:
        for pair in ("nopred/pred", "pred/blind"):
            r = row["paired"][name][pair]
            assert len(r["per_seed"]) == len(seeds), (row["name"], name, pair, r)
            lo, hi = r["ci95"]
            assert lo <= r["median"] <= hi, (row["name"], name, pair, r)
    assert row["blind"]["ok_fraction"]["mean"] == 1.0, (row["name"], "the baseline sees no one")
    if row["delta"] >= 0.99:
        assert row["pred"]["contacts"]["mean"] == 0, (row["name"], "contact at delta 0.99")
    r = row["paired"]["smoothness"]["nopred/pred"]
    print(
        f"{row['name']}: smoothness {row['nopred']['smoothness']['mean']:.2f} / "
        f"{row['pred']['smoothness']['mean']:.2f} (paired {r['median']:.2f} "
        f"[{r['ci95'][0]:.2f}, {r['ci95'][1]:.2f}]), contacts {row['pred']['contacts']['mean']}"
    )
print(f"reproduce check ok: {len(rows)} rows")
