import json

import numpy as np
import pytest

from dictionary import DatabaseError, SpiralFamily, load_database
from playback import HandChain


def test_default_family_is_96_spirals_with_required_fields(database, tmp_path):
    assert database.trajectories.shape == (96, 200, 3)
    assert database.joint_trajectories.shape == (96, 200, 25)
    assert np.allclose(database.trajectories[:, 0], 0.0)  # every spiral starts at the home position
    meta = database.metadata
    for key in (
        "schema_version",
        "params",
        "robot_file",
        "robot_sha256",
        "end_effector_link",
        "end_effector_offset",
        "ik_error_m",
    ):
        assert key in meta
    assert len(meta["params"]) == 96 and len(meta["ik_error_m"]) == 96
    assert meta["robot_file"] == "playback/robot/humanoid.urdf"
    assert max(meta["ik_error_m"]) <= 5e-4


def test_npz_round_trip_without_pickle(database, tmp_path):
    path = database.save(tmp_path / "db.npz")
    with np.load(path, allow_pickle=False) as npz:
        assert npz["trajectories"].dtype == np.float64
        assert json.loads(str(npz["metadata"]))["schema_version"] == 2
        assert list(npz["joint_names"]) == list(database.joint_names)
    again = load_database(path)
    assert np.array_equal(again.trajectories, database.trajectories)
    assert again.metadata == database.metadata


def test_stored_joint_trajectories_replay_the_spirals(robot, database):
    chain = HandChain(robot)
    idx = robot.chain_indices
    hand = np.stack([chain.forward(q[:, idx]) for q in database.joint_trajectories[::5]])
    assert np.abs(hand - chain.home() - database.trajectories[::5]).max() < 5e-4


def test_family_is_not_degenerate(database):
    cond = database.metadata["conditioning"]
    # Scaled copies or in-plane rotations would collapse the family to a few dimensions.
    assert cond["rank_1e-6"] >= 40
    assert cond["max_column_cosine"] < 0.99


def test_family_values_are_configurable():
    family = SpiralFamily(
        sizes_m=(0.02, 0.03),
        lengths_m=(0.01,),
        rotation_azimuths_deg=(0, 90),
        rotation_tilts_deg=(20, 20),
    )
    assert family.n_bases == 4
    assert SpiralFamily.from_dict(family.to_dict()) == family
    with pytest.raises(DatabaseError, match="unknown spiral family keys"):
        SpiralFamily.from_dict({"sizes": [1]})


def test_loading_rejects_non_databases(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"\x00\x01 not a zip")
    with pytest.raises(DatabaseError, match="junk.npz"):
        load_database(junk)
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(DatabaseError, match="missing trajectories"):
        load_database(tmp_path / "other.npz")
    with pytest.raises(DatabaseError, match="no such file"):
        load_database(tmp_path / "absent.npz")


def test_unreachable_family_is_refused():
    from pipeline import build_database

    with pytest.raises(DatabaseError, match="out of the robot's reach"):
        build_database(
            SpiralFamily(
                sizes_m=(0.3,),
                lengths_m=(0.2,),
                rotation_azimuths_deg=(0,),
                rotation_tilts_deg=(0,),
            ),
            samples=50,
        )


def test_files_written_atomically_are_as_readable_as_any_other(tmp_path):
    import os

    from dictionary.files import UMASK, write_atomic

    path = tmp_path / "out" / "result.json"
    write_atomic(path, lambda handle: handle.write(b"{}"))
    assert path.read_bytes() == b"{}" and list(path.parent.iterdir()) == [path]  # no temporary left
    if hasattr(os, "fchmod"):
        assert path.stat().st_mode & 0o777 == 0o666 & ~UMASK


def test_result_json_holds_json_s_values_to_the_bit_and_refuses_what_json_refuses():
    """readable_json formats values with orjson where it can: every double parses back to itself,
    and NaN, infinity, non-ASCII text and huge integers get json's own handling."""
    from dictionary.files import readable_json

    rng = np.random.default_rng(2)
    floats = np.concatenate(
        [rng.normal(size=2000) * 10.0 ** rng.integers(-320, 300, 2000), [0.0, -0.0, 5e-324, 1e16]]
    )
    record = {
        "x": floats.tolist(),
        "nested": {"a": [[1.5e-7, -2.0], [3, None]], "label": "é°", "big": 2**70},
        "flags": [True, False],
    }
    text = readable_json(record)
    back = json.loads(text)
    assert np.array_equal(np.array(back["x"]), floats) and back["nested"] == record["nested"]
    assert text.isascii() and "\\u00e9" in text  # escaped as json escapes it
    assert text.splitlines()[1].startswith(' "x": [')  # a line a key, each value on one line
    for bad in (float("nan"), float("inf")):
        with pytest.raises(ValueError):
            readable_json({"x": [1.0, bad]})
