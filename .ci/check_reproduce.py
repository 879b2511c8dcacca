"""CI smoke check of `iamp reproduce ... --quick --json FILE`: every row ran both arms and the
straight-line baseline ("blind"), with finite figures, no compile inside the loop, and no
robot-human contact with prediction at delta = 0.99."""

import json
import math
import sys

rows = json.load(open(sys.argv[1]))
expected = int(sys.argv[2])
assert len(rows) == expected, f"{len(rows)} rows, expected {expected}"
for row in rows:
    for arm in ("pred", "nopred", "blind"):
        m = row[arm]
        for key in ("smoothness", "completion_s", "plan_ms_p50"):
            assert math.isfinite(m[key]["mean"]), (row["name"], arm, key, m[key])
        assert m["compiles"]["mean"] == 0, (row["name"], arm, "compiled in the loop")
    assert row["blind"]["ok_fraction"]["mean"] == 1.0, (row["name"], "the baseline sees no one")
    if row["delta"] >= 0.99:
        assert row["pred"]["contacts"]["mean"] == 0, (row["name"], "contact at delta 0.99")
    print(
        f"{row['name']}: smoothness {row['nopred']['smoothness']['mean']:.2f} / "
        f"{row['pred']['smoothness']['mean']:.2f}, contacts {row['pred']['contacts']['mean']}"
    )
print(f"reproduce check ok: {len(rows)} rows")
