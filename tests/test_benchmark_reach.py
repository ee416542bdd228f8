"""The reach of the benchmark's ranking and what it scores (issue 26): bootstrap intervals over the seeds tell a
difference within the noise (a tie) from a real one, per fault family and on the leaderboard; every scored file's
SHA-256 is recorded; the shipped policies are checked against the digests kept beside them before they load, and a
policy loads without unpickling what prediction does not use."""

from __future__ import annotations

import base64
import hashlib
import json
import math
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from quadsim.agents.ddpg import ALGORITHMS, PolicyLoadError, load_policy
from quadsim.assets import POLICY_DIGESTS, PolicyDigestError, check_policy_digest, shipped_policy
from quadsim.campaigns import parse_campaign
from quadsim.campaigns.benchmark import leaderboard, leaderboard_text
from quadsim.campaigns.controllers import parse_controller
from quadsim.campaigns.report import controller_intervals, separation_table, write_report
from quadsim.campaigns.results import controller_files, write_manifest, write_results

POLICIES = Path(__file__).resolve().parents[1] / "assets" / "policies"


# ---------------------------------------------------------------------- synthetic tables, ground truth known
def synthetic(
    survival: dict[str, float], *, seeds: int = 30, flights: int = 40, rng: int = 0, family: str = "f"
) -> pa.Table:
    """A result table of faulty runs: per controller, per seed, ``flights`` flights each surviving with the given
    probability (independently: each seed is a fresh draw of the noise), RMSEs from one distribution for all."""
    gen = np.random.default_rng(rng)
    rows = []
    for controller, p in survival.items():
        for seed in range(seeds):
            for _ in range(flights):
                ok = bool(gen.random() < p)
                rows.append({
                    "controller": controller, "fault_family": family, "fault_kind": "bias_gain", "observer": False,
                    "seed": seed, "outcome": "survived" if ok else "crash",
                    "rmse_after_attitude": float(gen.lognormal(-4.0, 0.5)) if ok else math.nan,
                    "rmse_after_z": 0.01, "recovery_time_s": 0.0, "detection_delay_s": math.nan,
                })  # fmt: skip
    return pa.Table.from_pylist(rows)


def all_row(rows: list[dict]) -> dict:
    return next(r for r in rows if r["fault_family"] == "all")


def test_equal_survival_ties_and_a_clear_gap_does_not() -> None:
    """Two controllers of the same underlying survival (0.6) tie, in most draws of the table (the interval is a
    95 % one); two of 0.9 and 0.5 never do. Each table is a fixed draw (generator seeds 0..19)."""
    ties, gaps = [], []
    for draw in range(20):
        same = all_row(separation_table(synthetic({"a": 0.6, "b": 0.6}, rng=draw)))
        ties.append(same["tie"])
        apart = all_row(separation_table(synthetic({"good": 0.9, "poor": 0.5}, rng=100 + draw)))
        gaps.append(apart["tie"])
        assert apart["best"] == "good" and apart["margin_ci"][0] > 0
        assert apart["margin_ci"][0] <= apart["margin"] <= apart["margin_ci"][1]
        assert apart["leaders"] == 1 and apart["spread"] == pytest.approx(apart["margin"])
    assert sum(ties) >= 16, f"equal controllers tied in only {sum(ties)} of 20 draws"
    assert not any(gaps)


def test_the_leaderboard_shares_rank_ci_within_the_noise() -> None:
    """rank_ci = 1 + the controllers that beat this one beyond the noise: equal controllers share rank 1, a clearly
    worse one is behind both; the competition rank of equal scores is kept as it was."""
    table = pa.concat_tables([
        synthetic({"a": 0.6, "b": 0.6}, rng=3), synthetic({"worse": 0.3}, rng=4),
    ])  # fmt: skip
    board = {r["controller"]: r for r in leaderboard(table)}
    assert board["a"]["rank_ci"] == board["b"]["rank_ci"] == 1
    assert board["worse"]["rank_ci"] == 3 and set(board["worse"]["beaten_by"]) == {"a", "b"}
    assert board["a"]["rank"] != board["b"]["rank"]  # their point scores differ: the old rank tells them apart
    for r in board.values():
        lo, hi = r["survival_ci"]
        assert lo <= r["survival_rate"] <= hi
    text = leaderboard_text(list(board.values()), separation_table(table))
    assert "| rank_ci |" in text.splitlines()[0] and "| sha256 |" in text.splitlines()[0]


def test_a_survival_tie_falls_to_the_rmse() -> None:
    """Where survival ties, a clearly lower median RMSE beats (the leaderboard's second key)."""
    low, high = synthetic({"low": 0.6}, rng=5), synthetic({"high": 0.6}, rng=5)
    rmse = np.asarray(high.column("rmse_after_attitude").to_pylist()) * 3.0
    high = high.set_column(high.column_names.index("rmse_after_attitude"), "rmse_after_attitude", pa.array(rmse))
    intervals = controller_intervals(pa.concat_tables([low, high]))
    assert intervals["low"]["rank_ci"] == 1 and intervals["high"]["beaten_by"] == ["low"]


def test_with_three_seeds_the_interval_is_the_range_of_the_seeds() -> None:
    """A paired survival margin of 0.1, 0.2 and 0.3 on seeds 0, 1, 2 (10 flights each): its interval is
    [0.1, 0.3], as the report says; the same table gives the same interval every time (fixed generator)."""
    rows = []
    for seed, lost in enumerate((1, 2, 3)):  # controller b loses 1, 2, 3 of the 10 flights a survives
        for k in range(10):
            for controller, ok in (("a", True), ("b", k >= lost)):
                rows.append({"controller": controller, "fault_family": "f", "fault_kind": "bias_gain", "seed": seed,
                             "observer": False, "outcome": "survived" if ok else "crash",
                             "rmse_after_attitude": 0.01, "rmse_after_z": 0.01, "recovery_time_s": 0.0,
                             "detection_delay_s": math.nan})  # fmt: skip
    table = pa.Table.from_pylist(rows)
    row = all_row(separation_table(table))
    assert row["margin"] == pytest.approx(0.2) and row["margin_ci"] == pytest.approx((0.1, 0.3))
    assert row["tie"] is False and row["seeds"] == 3
    assert separation_table(table) == separation_table(table)
    assert controller_intervals(table) == controller_intervals(table)


def counted(survivors: dict[str, int], *, flights: int = 20, seeds: int = 1) -> pa.Table:
    """Faulty runs where, on every seed, the first ``survivors[c]`` of the ``flights`` flights of c survive."""
    rows = [
        {"controller": c, "fault_family": "f", "fault_kind": "bias_gain", "seed": seed, "observer": False,
         "outcome": "survived" if k < n else "crash", "rmse_after_attitude": 0.01 if k < n else math.nan,
         "rmse_after_z": 0.01, "recovery_time_s": 0.0, "detection_delay_s": math.nan}
        for c, n in survivors.items() for seed in range(seeds) for k in range(flights)
    ]  # fmt: skip
    return pa.Table.from_pylist(rows)


def test_one_seed_gives_no_interval_and_only_equal_scores_tie() -> None:
    """One seed (the quick benchmark's): nothing to resample, so no interval and no rank_ci; equal scores still
    tie, a difference is not called either way."""
    equal = all_row(separation_table(counted({"a": 12, "b": 12, "c": 4})))
    assert equal["margin"] == 0 and equal["margin_ci"] is None and equal["tie"] is True and equal["seeds"] == 1
    assert equal["leaders"] is None  # c's lower score is not called either way
    assert all_row(separation_table(counted({"a": 12, "b": 12, "c": 12})))["leaders"] == 3
    apart = all_row(separation_table(counted({"a": 12, "c": 4})))
    assert apart["margin"] == pytest.approx(0.4) and apart["margin_ci"] is None and apart["tie"] is None
    board = leaderboard(counted({"a": 12, "b": 12, "c": 4}))
    assert [r["rank"] for r in board] == [1, 1, 3]  # the competition rank of equal scores, as before
    assert all(r["rank_ci"] is None and r["survival_ci"] is None for r in board)
    assert "| 1 | a | 20 | 0.6 | - |" in leaderboard_text(board, [])


def test_the_report_writes_the_separation(tmp_path) -> None:
    """write_report: a section 'What separates the controllers' and separation.json, one object per family and
    'all', intervals as [low, high]."""
    spec = parse_campaign({"name": "reach", "controllers": ["pid"], "faults": [{"kind": "none"}]})
    write_manifest(tmp_path, spec, None)
    table = synthetic({"a": 0.9, "b": 0.5}, seeds=5, flights=8)
    extra = {c: [0.0] * table.num_rows for c in ("fault_magnitude", "fault_onset")}
    extra.update(fault_target=["T"] * table.num_rows, run_id=[str(i) for i in range(table.num_rows)],
                 error=[""] * table.num_rows, index=list(range(table.num_rows)))  # fmt: skip
    for name, values in extra.items():
        table = table.append_column(name, pa.array(values))
    write_results(tmp_path, [table])
    text = write_report(tmp_path).read_text()
    assert "## What separates the controllers" in text and "| fault_family | runs | seeds | best |" in text
    rows = json.loads((tmp_path / "separation.json").read_text())
    assert [r["fault_family"] for r in rows] == ["f", "all"]
    assert rows[-1]["best"] == "a" and len(rows[-1]["margin_ci"]) == 2 and rows[-1]["tie"] is False


# ---------------------------------------------------------------------- the files scored
def factory(*, params, control_dt, n):  # a user factory of this module, for its source file's digest
    raise NotImplementedError


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_each_scored_file_is_recorded_with_its_sha256(tmp_path) -> None:
    """campaign.json and the leaderboard rows: the policy .zip's and the factory module's SHA-256; none for PID."""
    spec = parse_campaign({
        "name": "scored", "controllers": ["pid", "ddpg:shipped+ftc", "test_benchmark_reach:factory"],
        "faults": [{"kind": "none"}],
    })  # fmt: skip
    files = controller_files(spec)
    assert files["pid"] is None
    assert files["ddpg:shipped+ftc"] == {"file": str(shipped_policy("ddpg")), "sha256": sha256(shipped_policy("ddpg"))}
    assert files["test_benchmark_reach:factory"] == {"file": __file__, "sha256": sha256(Path(__file__))}
    write_manifest(tmp_path, spec, None)
    assert json.loads((tmp_path / "campaign.json").read_text())["controllers"] == files
    table = pa.concat_tables([synthetic({"pid": 0.5}, seeds=2), synthetic({"ddpg:shipped+ftc": 0.5}, seeds=2)])
    board = {r["controller"]: r for r in leaderboard(table, files=files)}
    assert board["pid"]["sha256"] is None and board["ddpg:shipped+ftc"]["sha256"] == files["ddpg:shipped+ftc"]["sha256"]
    text = leaderboard_text(list(board.values()), [])
    assert f"| {files['ddpg:shipped+ftc']['sha256'][:16]} |" in text


# ---------------------------------------------------------------------- shipped policies and their digests
def test_every_shipped_policy_matches_its_listed_digest() -> None:
    listed = json.loads((POLICIES / POLICY_DIGESTS).read_text())
    zips = sorted(p.name for p in POLICIES.glob("*.zip"))
    assert sorted(listed) == zips
    for name in zips:
        assert check_policy_digest(POLICIES / name) == sha256(POLICIES / name) == listed[name]


@pytest.fixture
def policy_copy(tmp_path) -> Path:
    """psi_ddpg.zip copied with its sidecar and the digest list."""
    for name in ("psi_ddpg.zip", "psi_ddpg.json", POLICY_DIGESTS):
        shutil.copy(POLICIES / name, tmp_path / name)
    return tmp_path / "psi_ddpg.zip"


def comment(path: Path, text: bytes) -> None:
    """Change the zip archive's comment: the archive stays whole (every member passes its CRC), its bytes differ."""
    with zipfile.ZipFile(path, "a") as archive:
        archive.comment = text


def test_a_tampered_shipped_policy_is_refused_naming_the_file(policy_copy) -> None:
    assert check_policy_digest(policy_copy) == sha256(POLICIES / "psi_ddpg.zip")
    load_policy(policy_copy)  # the untouched copy loads
    comment(policy_copy, b"not the shipped file")
    with pytest.raises(PolicyLoadError, match="SHA-256") as info:
        load_policy(policy_copy)
    assert str(policy_copy) in str(info.value) and POLICY_DIGESTS in str(info.value)
    with pytest.raises(PolicyDigestError, match=str(policy_copy)):
        check_policy_digest(policy_copy)
    with pytest.raises(ValueError, match=str(policy_copy)):  # a campaign fails before anything flies
        parse_controller(f"ddpg:{policy_copy}+ftc")


def test_a_policy_no_list_names_is_the_users_own(policy_copy) -> None:
    own = policy_copy.with_name("mine.zip")
    shutil.copy(policy_copy, own)
    comment(own, b"trained by me")
    assert check_policy_digest(own) is None
    load_policy(own)
    (policy_copy.parent / POLICY_DIGESTS).write_text("[not json")
    with pytest.raises(PolicyLoadError, match=POLICY_DIGESTS):
        load_policy(policy_copy)


class _Touch:
    """Unpickled, touches a file: a stand-in for code a policy file could run when it loads."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return (Path.touch, (self.path,))


def test_loading_does_not_unpickle_what_prediction_does_not_use(tmp_path) -> None:
    """A policy whose pickled learning-rate schedule runs code: SB3's plain load runs it (the file is live),
    load_policy replaces the entry unread, and the policy acts as the original."""
    import cloudpickle

    original = shipped_policy("ddpg")
    doctored = tmp_path / "doctored.zip"
    marker = tmp_path / "ran"
    with zipfile.ZipFile(original) as src, zipfile.ZipFile(doctored, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            content = src.read(info)
            if info.filename == "data":
                data = json.loads(content)
                assert ":serialized:" in data["lr_schedule"]
                data["lr_schedule"][":serialized:"] = base64.b64encode(cloudpickle.dumps(_Touch(marker))).decode()
                content = json.dumps(data).encode()
            dst.writestr(info, content)
    ALGORITHMS["ddpg"].load(doctored, device="cpu")
    assert marker.exists(), "the doctored entry must run when unpickled, or this test proves nothing"
    marker.unlink()
    model = load_policy(doctored, algo="ddpg")
    assert not marker.exists()
    obs = np.random.default_rng(0).uniform([-3, -3, -50], [3, 3, 50], size=(64, 3)).astype(np.float32)
    expected, _ = load_policy(original, algo="ddpg").predict(obs, deterministic=True)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], expected)
