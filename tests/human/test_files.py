"""Demonstration files into a MotionDatabase (``human.load_database``) and ``iamp train``."""

import json

import numpy as np
import pytest

from iamp_jax import human


def _point_files(root, n_subjects=2, seed=5):
    """One-point CSV reaches of synthetic subjects, one folder per person."""
    db = human.to_points(
        human.synthetic.table_task(n_subjects=n_subjects, demos_per_subject=1, seed=seed)
    )
    files = []
    root.mkdir(exist_ok=True)
    for i, d in enumerate(db):
        folder = root / f"person{d.subject}"
        folder.mkdir(exist_ok=True)
        files.append(human.save_csv(d, human.POINT_1, folder / f"take{i}.csv"))
    return db, files


def _write_ts(path, series, labels):
    lines = ["@problemName toy", "@univariate true", "@classLabel true a b", "@data"]
    lines += [",".join(f"{v:g}" for v in s) + f":{c}" for s, c in zip(series, labels)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_point_csv_files_load_with_their_folders_as_subjects(tmp_path):
    db, files = _point_files(tmp_path)
    got = human.load_database(files, human.POINT_1, fps=db[0].fps, subjects="folder")
    assert got.skeleton.name == "POINT_1" and len(got) == len(db)
    assert got.subjects == tuple(f"person{s}" for s in db.subjects)
    for a, b in zip(got, db):
        seen = a.valid[..., None]
        np.testing.assert_array_equal(a.valid, b.valid)
        np.testing.assert_allclose(np.where(seen, a.positions, 0), np.where(seen, b.positions, 0),
                                   atol=1e-5)  # fmt: skip
        np.testing.assert_array_equal(a.labels, b.labels)
    by_file = human.load_database(files, human.POINT_1, fps=db[0].fps)
    assert by_file.subjects == tuple(f.stem for f in files)
    assert got.meta["files"] == [str(f) for f in files]


def test_ts_files_are_one_point_series_with_their_classes_as_actions(tmp_path):
    rng = np.random.default_rng(0)
    ts = _write_ts(tmp_path / "toy_TRAIN.ts", rng.normal(size=(4, 12)), ["a", "b", "b", "a"])
    db = human.load_database([ts], fps=30.0)
    assert db.skeleton.name == "POINT_1" and len(db) == 4
    assert db.action_names == ("a", "b") and [int(d.labels[0]) for d in db] == [0, 1, 1, 0]
    assert db.subjects == ("toy_TRAIN",) and db[0].fps == 30.0
    csv = human.save_csv(db[0], human.POINT_1, tmp_path / "one.csv")
    with pytest.raises(ValueError, match="pass .ts files alone"):
        human.load_database([ts, csv])
    with pytest.raises(ValueError, match="one point per frame"):
        human.load_database([ts], human.KINECT_UPPER_10)


def test_bad_files_and_settings_get_clear_errors(tmp_path):
    _, files = _point_files(tmp_path)
    with pytest.raises(ValueError, match="lacks columns"):  # one-point files, default skeleton
        human.load_database(files)
    with pytest.raises(ValueError, match="unknown demonstration format"):
        human.load_database([tmp_path / "a.json"])
    with pytest.raises(ValueError, match="no such file"):
        human.load_database([tmp_path / "missing.csv"])
    with pytest.raises(ValueError, match="subjects must be one of"):
        human.load_database(files, human.POINT_1, subjects="person")
    with pytest.raises(ValueError, match="positive frame rate"):
        human.load_database(files, human.POINT_1, fps=0.0)
    with pytest.raises(ValueError, match="no demonstration files"):
        human.load_database([])
    with pytest.raises(ValueError, match="unknown skeleton"):
        human.skeleton_named("KINECT_25")
    npz = human.save_npz(human.load_csv(files[0], human.POINT_1), tmp_path / "one.npz")
    with pytest.raises(ValueError, match="pass the matching skeleton .POINT_1"):
        human.load_database([npz])


def test_train_command_takes_point_files_and_scores_held_out_ones(tmp_path, capsys):
    from iamp_jax.cli import main
    from iamp_jax.predict import IntentionPredictor

    db, files = _point_files(tmp_path / "train")
    _, test = _point_files(tmp_path / "test", n_subjects=1, seed=11)
    model, report = tmp_path / "point.npz", tmp_path / "report.json"
    argv = ["train", *map(str, files), "--skeleton", "POINT_1", "--subjects", "folder", "--test",
            *map(str, test), "--out", str(model), "--json", str(report), "--quick"]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "on POINT_1, 2 subjects, 4 actions" in out
    assert "constant velocity" in out and "1-NN DTW" in out and "hold still" in out
    got = json.loads(report.read_text())
    assert got["subjects"] == [f"person{s}" for s in db.subjects]
    assert got["test"]["windows"] > 0 and np.isfinite(got["test"]["mhd_cm"])
    assert IntentionPredictor.load(model).skeleton_.name == "POINT_1"
    # a saved model, scored again on the same held-out files: the same figures
    again = tmp_path / "again.json"
    assert main(["evaluate", str(model), *map(str, test), "--train", *map(str, files),
                 "--subjects", "folder", "--json", str(again)]) == 0  # fmt: skip
    assert "1-NN DTW" in capsys.readouterr().out
    res = json.loads(again.read_text())["test"]
    for key in ("windows", "mhd_cm", "mhd_cv_cm", "action_acc", "action_acc_1nn_dtw"):
        assert res[key] == pytest.approx(got["test"][key], rel=1e-5), key
    assert main(["evaluate", str(model), str(test[0])]) == 0
    assert "pass them with --train" in capsys.readouterr().out
    assert main(["evaluate", str(tmp_path / "missing.npz"), str(test[0])]) == 2
    capsys.readouterr()
    # the demo's person is tracked as KINECT_UPPER_10: a one-point model is refused
    assert main(["demo", "--quick", "--model", str(model), "--out", str(tmp_path / "d")]) == 2
    assert "predicts the POINT_1 skeleton" in capsys.readouterr().err
    # the default skeleton cannot read one-point files: a clear message, exit 2
    assert main(["train", *map(str, files), "--out", str(model)]) == 2
    assert "lacks columns" in capsys.readouterr().err


def test_a_folder_stands_for_the_demonstration_files_under_it(tmp_path):
    db, files = _point_files(tmp_path / "rec")
    (tmp_path / "rec" / "notes.md").write_text("not a demonstration")
    hidden = tmp_path / "rec" / ".trash"
    hidden.mkdir()
    human.save_csv(db[0], human.POINT_1, hidden / "old.csv")
    got = human.load_database([tmp_path / "rec"], human.POINT_1, fps=db[0].fps, subjects="folder")
    assert got.meta["files"] == sorted(str(f) for f in files)
    want = human.load_database(sorted(files), human.POINT_1, fps=db[0].fps, subjects="folder")
    assert got.subjects == want.subjects and len(set(got.subjects)) == 2
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a.positions, b.positions)
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="holds no demonstration files"):
        human.load_database([tmp_path / "empty"])
