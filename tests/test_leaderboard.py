"""The leaderboard with real parts: a SQLite file and a PostgreSQL server of its own (the tests of
concurrency, caps, duplicates and a killed server run on both), the server on loopback (uvicorn in
its own process), Debian's chromium through selenium, concurrent and hostile submissions."""

import contextlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import numpy as np
import pytest
import sqlalchemy
from click.testing import CliRunner

from midbench.cli import main
from midbench.cli_leaderboard import reference_results
from midbench.envs.tasks import TASKS
from midbench.leaderboard.export import export_site
from midbench.leaderboard.pages import submission_page
from midbench.leaderboard.store import Store, SubmissionError, database_url
from midbench.results import checksum, expected_episodes, parse, save

from leaderboard_server import Server, free_port
from postgres_cluster import Cluster, server_binaries
from scoring_helpers import made_up_results

HOSTILE_NAME = '<img src=x onerror="document.title=\'pwned\'"><script>document.title="pwned"</script>'


def _body(task, agent, seeds=(0, 1, 2), mean=-5.0, split="val", rng_seed=0) -> bytes:
    results = made_up_results(task, agent, seeds, mean, split=split, rng_seed=rng_seed)
    return json.dumps(results.to_document()).encode()


def _reference_dir(directory: Path, agents=(("scratch", -6.5), ("blind", -7.5)), tasks=("MidNav", "MidPlan"),
                   splits=("val",)) -> Path:
    """Made-up reference results (what the reference study ships in baselines/reference, as its
    agents land: none ship while study-2.1 runs)."""
    directory.mkdir(parents=True, exist_ok=True)
    for task in tasks:
        offset = 0.0 if TASKS[task].goal_reaching else 10.0  # MidExplore's returns are never below 0
        for agent, mean in agents:
            for split in splits:
                save(made_up_results(task, agent, [0, 1, 2], mean + offset, split=split, rng_seed=7),
                     directory / f"{task}_{agent.replace(':', '-')}_{split}.json")
    return directory


@pytest.fixture(scope="session")
def postgresql():
    binaries = server_binaries()
    if binaries is None:
        pytest.skip("PostgreSQL is not installed (Debian: apt-get install postgresql; .ci/run installs it)")
    cluster = Cluster(binaries)
    yield cluster
    cluster.stop()


@pytest.fixture
def board_db(request, tmp_path) -> str:
    """The board's database: a SQLite file, or (``BOTH_DATABASES``) a new PostgreSQL database."""
    if getattr(request, "param", "sqlite") == "postgresql":
        return request.getfixturevalue("postgresql").new_database()
    return str(tmp_path / "board.sqlite")


# The store's and the server's guarantees that hang on the database's locking run on both.
# PostgreSQL's runs are in the full suite, not the edit loop's (-m "not slow"): a cluster and a database each.
BOTH_DATABASES = pytest.mark.parametrize("board_db", ["sqlite", pytest.param("postgresql", marks=pytest.mark.slow)],
                                         indirect=True)


def _rows(db: str, sql: str) -> list[tuple]:
    engine = sqlalchemy.create_engine(database_url(db))
    try:
        with engine.connect() as connection:
            return [tuple(row) for row in connection.exec_driver_sql(sql)]
    finally:
        engine.dispose()


@pytest.fixture
def store_and_token(board_db, tmp_path):
    store = Store(board_db, _reference_dir(tmp_path / "reference"))
    return store, store.add_user("alice")


@pytest.fixture
def server(board_db, store_and_token, tmp_path):
    running = Server(board_db, daily_cap=2, reference=tmp_path / "reference")  # the store's own reference
    yield running
    running.kill()


@BOTH_DATABASES
def test_api_against_a_real_database(server, store_and_token):
    _, token = store_and_token
    for agent, mean in (("scratch", -6), ("blind", -7), ("feature:normal", -2)):
        seeds = (0, 1, 2, 3, 4) if agent == "feature:normal" else (0, 1, 2)  # 5 vs 3 seeds: p can reach 1/56
        response = server.submit(_body("MidNav", agent, seeds=seeds, mean=mean), token)
        assert response.status_code == 201, response.text
    board = httpx.get(server.url + "/api/boards/MidNav/val").json()
    ours = [e for e in board["entries"] if e["user"] == "alice"]  # the server also loaded the reference results
    assert [e["agent"] for e in ours] == ["feature:normal", "scratch", "blind"]
    best = ours[0]
    assert best["significant"] and best["rr_blind"] > 1 and best["user"] == "alice" and best["seeds"] == [0, 1, 2, 3, 4]
    page = httpx.get(server.url + "/boards/MidNav-val.html").text
    assert "feature:<wbr>normal" in page and "RR_blind" in page  # the name may wrap after its colon
    submission = httpx.get(server.url + f"/api/submissions/{best['id']}").json()
    assert submission["agent"] == "feature:normal"
    assert submission["episodes"] == 5 * len(expected_episodes("MidNav", "val"))
    assert httpx.get(server.url + "/api/boards/MidNav/challenge").status_code == 404  # a board nobody entered
    missing = httpx.get(server.url + "/submissions/999.html")
    assert missing.status_code == 404 and "No such submission." in missing.text
    for huge in ("99999999999999999999999", str(2**63)):
        assert httpx.get(server.url + f"/api/submissions/{huge}").status_code == 404
        assert httpx.get(server.url + f"/submissions/{huge}.html").status_code == 404


@BOTH_DATABASES
def test_tokens_duplicates_and_the_daily_cap(server, store_and_token):
    store, token = store_and_token
    body = _body("MidPlan", "scratch")
    assert server.submit(body, None).status_code == 401
    assert server.submit(body, "not-a-token").status_code == 401
    assert server.submit(body, token).status_code == 201
    duplicate = server.submit(body, token)
    assert duplicate.status_code == 409 and "submitted already" in duplicate.json()["error"]
    tests = [_body("MidNav", f"agent_{k}", seeds=(0,), split="test", rng_seed=k) for k in range(3)]
    assert [server.submit(b, token).status_code for b in tests] == [201, 201, 429]
    assert "daily cap" in server.submit(tests[2], token).json()["error"]
    assert server.submit(_body("MidPlan", "blind", mean=-9), token).status_code == 201  # val has its own cap
    # the cap (2, set by the server's --daily-cap) is the store's: a local submit honours it too
    assert store.daily_cap == 2
    with pytest.raises(SubmissionError, match="daily cap"):
        store.submit(token, _body("MidNav", "agent_9", seeds=(0,), split="test", rng_seed=9))
    hashes = [row[0] for row in _rows(server.db, "SELECT token_hash FROM users")]
    assert token not in hashes and len(hashes[0]) == 64


def _hostile_bodies(valid: bytes) -> list[tuple[str, bytes]]:
    rng = np.random.default_rng(0)
    document = json.loads(valid)
    cases = [("empty", b""), ("not json", b"{{{"), ("a list", b"[1, 2]"), ("a string", b'"results"'),
             ("nan", valid.replace(b'"return":', b'"return":NaN,"x":', 1)), ("not utf-8", b"\xff\xfe" * 100),
             ("deep nesting", b"[" * 100_000 + b"]" * 100_000), ("truncated", valid[: len(valid) // 2])]
    for k in range(150):
        cases.append((f"random bytes {k}", rng.integers(0, 256, int(rng.integers(1, 2000)), dtype=np.uint8).tobytes()))
    for field in ("schema", "task", "split", "seeds", "episodes", "checksum", "agent", "benchmark_version"):
        for value in (None, 1, "x", [], {}, "<script>alert(1)</script>", 10**30):
            changed = dict(document, **{field: value})
            cases.append((f"{field}={value!r}", json.dumps(changed).encode()))
    for k in range(40):
        episodes = [dict(e) for e in document["episodes"]]
        episodes[k]["return"] = ["high", None, {}, 1e308 * 10 if k % 2 else "1"][k % 4]
        cases.append((f"episode {k} return", json.dumps(dict(document, episodes=episodes)).encode()))
    return cases


@pytest.mark.slow
def test_hundreds_of_malformed_and_hostile_submissions_are_refused_cleanly(server, store_and_token):
    store, token = store_and_token
    valid = _body("MidNav", "scratch")
    cases = _hostile_bodies(valid)
    before = store.submission_ids()
    assert len(cases) > 250
    for name, body in cases:
        response = server.submit(body, token)
        assert 400 <= response.status_code < 500, (name, response.status_code, response.text[:200])
        assert "error" in response.json()
    huge = server.submit(b" " * (17 * 1024 * 1024), token)
    assert huge.status_code == 413
    assert server.submit(valid, "wrong" * 100).status_code == 401
    assert store.submission_ids() == before
    assert server.submit(valid, token).status_code == 201


@pytest.mark.slow
@BOTH_DATABASES
def test_fifty_concurrent_submissions_are_all_stored(server, store_and_token):
    store, token = store_and_token
    bodies = [_body("MidPlan", f"agent_{k:02d}", seeds=(0, 1), mean=-5 + k / 10, rng_seed=k) for k in range(50)]
    before = len(store.submission_ids())
    reference = len(store.board("MidPlan", "val")["entries"])
    store.set_cap("val_daily_cap", 50)  # the store's, read at each submission
    with ThreadPoolExecutor(50) as pool:
        statuses = list(pool.map(lambda b: server.submit(b, token).status_code, bodies))
    assert statuses == [201] * 50
    assert len(store.submission_ids()) == before + 50
    assert len(store.board("MidPlan", "val")["entries"]) == reference + 50


@pytest.mark.slow
@BOTH_DATABASES
def test_the_daily_cap_and_duplicates_hold_under_concurrent_submissions(server, store_and_token):
    _, token = store_and_token  # the server's cap is 2 test submissions a day
    bodies = [_body("MidPlan", f"rush-{k}", split="test", rng_seed=k) for k in range(12)]
    with ThreadPoolExecutor(12) as pool:
        codes = sorted(r.status_code for r in pool.map(lambda b: server.submit(b, token), bodies))
    assert codes == [201] * 2 + [429] * 10
    same = _body("MidNav", "twin", rng_seed=99)
    with ThreadPoolExecutor(10) as pool:
        codes = sorted(r.status_code for r in pool.map(lambda _: server.submit(same, token), range(10)))
    assert codes == [201] + [409] * 9  # a lost race is a duplicate, never a 5xx


@pytest.mark.slow
@BOTH_DATABASES
def test_the_val_cap_holds_under_a_burst(server, store_and_token):
    """40 junk val entries in 22 s once moved the reference agents' q-values (issue 38)."""
    store, token = store_and_token
    store.set_cap("val_daily_cap", 5)
    bodies = [_body("MidPlan", f"junk-{k}", seeds=(0, 1), rng_seed=100 + k) for k in range(20)]
    with ThreadPoolExecutor(20) as pool:
        responses = list(pool.map(lambda b: server.submit(b, token), bodies))
    assert sorted(r.status_code for r in responses) == [201] * 5 + [429] * 15
    assert all("daily cap of val submissions" in r.json()["error"] for r in responses if r.status_code == 429)
    mallory = store.add_user("mallory")  # the cap is a user's, not the board's
    assert server.submit(_body("MidPlan", "mallorys", seeds=(0, 1), rng_seed=200), mallory).status_code == 201


@BOTH_DATABASES
def test_the_same_episodes_under_another_name_or_time_are_a_duplicate(server, store_and_token):
    _, token = store_and_token
    document = json.loads(_body("MidNav", "original", rng_seed=5))
    assert server.submit(json.dumps(document).encode(), token).status_code == 201
    relabelled = {"seeds": [9, 8, 7], "episodes": [{**e, "seed": 9 - e["seed"]} for e in reversed(document["episodes"])]}
    for change in ({"agent": "renamed"}, {"created": "2030-01-01T00:00:00+00:00"}, {"package_version": "9.9"},
                   {"seeds": document["seeds"][::-1]}, relabelled):
        copy = {**document, **change}
        copy["checksum"] = checksum(copy)
        response = server.submit(json.dumps(copy).encode(), token)
        assert response.status_code == 409 and "these episodes were submitted already" in response.json()["error"]
    # another agent that scores the same on every episode but is not the same records: stored
    bumped = [{**e, "collisions": e["collisions"] + 1 if e["collisions"] < e["length"] else e["collisions"] - 1}
              for e in document["episodes"]]
    twin = {**document, "agent": "twin", "episodes": bumped}
    twin["checksum"] = checksum(twin)
    assert server.submit(json.dumps(twin).encode(), token).status_code == 201


@BOTH_DATABASES
def test_one_seed_s_episodes_under_two_seed_labels_are_refused(server, store_and_token):
    """Seed 0's records again as seed 1 would be one sample counted twice by every seed-level test."""
    store, token = store_and_token
    document = json.loads(_body("MidNav", "cloned_seeds", seeds=(0, 1), rng_seed=11))
    seed0 = [e for e in document["episodes"] if e["seed"] == 0]
    cloned = {**document, "episodes": seed0 + [{**e, "seed": 1} for e in seed0]}
    cloned["checksum"] = checksum(cloned)
    before = store.submission_ids()
    response = server.submit(json.dumps(cloned).encode(), token)
    assert response.status_code == 422
    assert "seeds 0 and 1 of cloned_seeds have the same episodes" in response.json()["error"]
    assert store.submission_ids() == before  # nothing stored
    assert server.submit(json.dumps(document).encode(), token).status_code == 201  # its own seed 1: taken


@pytest.mark.slow
@BOTH_DATABASES
def test_a_server_killed_mid_submission_leaves_the_store_intact(board_db, store_and_token):
    store, token = store_and_token
    server = Server(board_db)
    bodies = [_body("MidExplore", f"agent_{k:02d}", seeds=(0, 1), mean=5 + k, rng_seed=k) for k in range(60)]
    acknowledged = []

    def send(body):
        try:
            response = server.submit(body, token)
            if response.status_code == 201:
                acknowledged.append(response.json()["id"])
        except httpx.HTTPError:
            pass

    with ThreadPoolExecutor(8) as pool:
        futures = [pool.submit(send, b) for b in bodies]
        while len(acknowledged) < 3:
            time.sleep(0.01)
        server.kill()
        for f in futures:
            f.result()
    assert 3 <= len(acknowledged) < len(bodies)  # the kill came while submissions were still arriving
    if "://" not in board_db:
        assert _rows(board_db, "PRAGMA integrity_check") == [("ok",)]
    documents = [row[0] for row in _rows(board_db, "SELECT document FROM submissions")]
    reopened = Store(board_db)
    ids = reopened.submission_ids()
    assert set(acknowledged) <= set(ids)  # nothing acknowledged was lost
    explore = [i for i in ids if [reopened.submission(i)[key] for key in ("task", "split")] == ["MidExplore", "val"]]
    assert len(reopened.board("MidExplore", "val")["entries"]) == len(explore)  # the board matches the entries
    for document in documents:
        parse(document)  # every stored entry is whole


@contextlib.contextmanager
def _browser():
    """Headless Chromium, 1,400 px wide, quit after. Its temporary files (a socket folder it leaves)
    go to a short-named folder of its own, removed after: not /tmp, and not a test's tmp_path, whose
    path under xdist is too long for a socket's (at most 107 bytes: Chromium would not start)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    for argument in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                     "--window-size=1400,1200"):
        options.add_argument(argument)
    with tempfile.TemporaryDirectory(prefix="chromium-") as temporary:
        service = Service("/usr/bin/chromedriver", env={**os.environ, "TMPDIR": temporary})
        driver = webdriver.Chrome(service=service, options=options)
        try:
            yield driver
        finally:
            driver.quit()


@pytest.mark.slow
def test_the_page_in_a_real_headless_browser(server, store_and_token, tmp_path):
    from selenium.webdriver.common.by import By

    _, token = store_and_token
    for agent, mean in (("scratch", -6), ("blind", -7), (HOSTILE_NAME[:80], -1), ("feature:normal", -5.5)):
        assert server.submit(_body("MidNav", agent, mean=mean), token).status_code == 201
    with _browser() as driver:
        driver.get(server.url + "/boards/MidNav-val.html")
        assert driver.title == "MidNav (val)"
        driver.save_screenshot(str(tmp_path / "board.png"))
        print(f"screenshot: {tmp_path / 'board.png'}")
        rows = driver.find_elements(By.CSS_SELECTOR, "#board tbody tr")
        assert len(rows) == 4 + 2  # ours, and the fixture's reference scratch and blind
        cells = [r.find_elements(By.TAG_NAME, "td") for r in rows]
        ours = [k for k, c in enumerate(cells) if c[2].text.startswith("alice")]
        assert cells[ours[0]][1].text == HOSTILE_NAME[:80]  # our best, shown as text
        assert "sig" in rows[ours[0]].get_attribute("class")
        headers = [h.text for h in driver.find_elements(By.CSS_SELECTOR, "#board th")]
        shown = [float(c[headers.index("mean return")].text) for c in cells]
        assert shown == sorted(shown, reverse=True)  # ranked (by RR_blind, so by return)
        assert {"RR_blind", "success", "SPL", "mean return", "q", "episodes"} <= set(headers)
        assert all(c[headers.index("success")].text not in ("", "-") for c in cells)  # episode-level metrics
        assert driver.execute_script("return document.getElementById('chart').naturalWidth") > 300
        assert "How to read this" in driver.page_source
        submitters = [c[2].text for c in cells]
        assert "midbench-baselines (reference)" in submitters and "alice (self-reported)" in submitters
        # sorting: a click on "mean return" orders the rows by it, a second click reverses them
        column = headers.index("mean return")
        header = driver.find_elements(By.CSS_SELECTOR, "#board th")[column]
        header.click()
        ascending = [float(r.find_elements(By.TAG_NAME, "td")[column].text)
                     for r in driver.find_elements(By.CSS_SELECTOR, "#board tbody tr")]
        assert ascending == sorted(ascending)
        header.click()
        descending = [float(r.find_elements(By.TAG_NAME, "td")[column].text)
                      for r in driver.find_elements(By.CSS_SELECTOR, "#board tbody tr")]
        assert descending == sorted(ascending, reverse=True)
        rows = driver.find_elements(By.CSS_SELECTOR, "#board tbody tr")
        hostile = [r for r in rows if r.find_elements(By.TAG_NAME, "td")[1].text == HOSTILE_NAME[:80]]
        hostile[0].find_element(By.TAG_NAME, "a").click()
        assert driver.title.endswith(HOSTILE_NAME[:80])  # the name as text; run as script it would be "pwned"
        assert not driver.find_elements(By.TAG_NAME, "img")
        assert "Mean return per seed" in driver.page_source and "Self-reported" in driver.page_source
        assert "{" not in driver.find_element(By.TAG_NAME, "table").text  # no raw Python dict
        driver.get(server.url + "/index.html")
        index = driver.find_element(By.TAG_NAME, "table").text
        assert all(task in index for task in ("MidNav", "MidExplore", "MidPlan")) and "test" in index
        assert f"MidNav {len(rows)} entries" in index  # its val board, as above
        assert "no entries yet" in index  # MidExplore's boards: no reference results, no submission


def test_a_board_with_blind_but_no_scratch_is_calibrated_and_says_what_waits(tmp_path):
    db, reference = tmp_path / "blind-only.sqlite", _reference_dir(tmp_path / "blind-only", agents=(("blind", -7.5),),
                                                                    tasks=("MidPlan",))
    token = Store(str(db), reference).add_user("alice")
    server = Server(db, reference=reference)  # blind alone, not the shipped reference directory
    try:
        assert server.submit(_body("MidPlan", "feature:normal", mean=-5), token).status_code == 201
        board = httpx.get(server.url + "/api/boards/MidPlan/val").json()
        assert all(e["rr_blind"] is not None and e["q_value"] is None for e in board["entries"])
        assert any("No reference scratch entry yet" in n for n in board["notes"])
        page = httpx.get(server.url + "/boards/MidPlan-val.html").text
        assert "No reference scratch entry yet" in page and "2 entries" in page and 'id="chart"' in page
        assert server.submit(_body("MidExplore", "scratch", mean=5), token).status_code == 201
        explore = httpx.get(server.url + "/api/boards/MidExplore/val").json()
        assert all(e["coverage_m2"] is not None and e["rr_blind"] is None for e in explore["entries"])
        assert any("No reference blind entry yet" in n for n in explore["notes"])
        assert httpx.get(server.url + "/boards/MidExplore-val.png").status_code == 404
    finally:
        server.kill()


def test_a_calibration_at_r_min_leaves_the_board_valid_json(tmp_path):
    reference = tmp_path / "floor"
    reference.mkdir()
    save(made_up_results("MidNav", "blind", [0, 1, 2], -10.0, seed_sd=0, episode_sd=0), reference / "b.json")
    store = Store(str(tmp_path / "floor.sqlite"), reference)
    store.submit(store.add_user("alice"), _body("MidNav", "feature:normal", mean=-5))
    board = store.board("MidNav", "val")
    json.dumps(board, allow_nan=False)  # what the API and the export write
    ours = next(e for e in board["entries"] if e["agent"] == "feature:normal")
    assert ours["rr_blind"] is None and "not computable: rr_blind" in ours["note"]


def test_an_entrys_interval_stays_put_when_someone_else_submits(tmp_path):
    store = Store(str(tmp_path / "stable.sqlite"), _reference_dir(tmp_path / "reference"))
    store.submit(store.add_user("alice"), _body("MidNav", "feature:normal", mean=-5))

    def alices():
        entry = next(e for e in store.board("MidNav", "val")["entries"] if e["agent"] == "feature:normal")
        return entry["rr_low"], entry["rr_high"]

    before = alices()
    # bob's entry sorts before alice's: with an agent's place among the agents in its seed, hers moved
    store.submit(store.add_user("bob"), _body("MidNav", "feature:curvature", mean=-4, rng_seed=3))
    assert len(store.board("MidNav", "val")["entries"]) == 4 and alices() == before


def test_a_submitters_own_blind_and_scratch_never_set_the_board(server, store_and_token):
    _, token = store_and_token
    assert server.submit(_body("MidNav", "feature:normal", mean=-5), token).status_code == 201
    before = {e["key"]: e["rr_blind"] for e in httpx.get(server.url + "/api/boards/MidNav/val").json()["entries"]}
    # a fake blind next to r_min (-10) would blow every RR_blind up if it were taken as the calibration
    assert server.submit(_body("MidNav", "blind", mean=-9.999, rng_seed=3), token).status_code == 201
    assert server.submit(_body("MidNav", "scratch", mean=-20, rng_seed=4), token).status_code == 201
    board = httpx.get(server.url + "/api/boards/MidNav/val").json()
    assert board["calibration"].startswith("blind (#") and board["control"].startswith("scratch (#")
    reference = {e["key"] for e in board["entries"] if e["user"] == "midbench-baselines"}
    assert board["calibration"] in reference and board["control"] in reference
    after = {e["key"]: e["rr_blind"] for e in board["entries"]}
    assert all(after[k] == pytest.approx(v) for k, v in before.items())


def test_static_export_has_the_same_pages(server, store_and_token, tmp_path):
    store, token = store_and_token
    for agent, mean in (("scratch", -6), ("blind", -7)):
        server.submit(_body("MidPlan", agent, mean=mean), token)
    written = export_site(store, tmp_path / "site")
    assert (tmp_path / "site" / "index.html").is_file()
    charts = [b for b in store.boards() if any(e["rr_blind"] is not None for e in b["entries"])]
    assert len(written) == 1 + 2 * len(store.boards()) + len(charts) + 2 * len(store.submission_ids())
    exported = (tmp_path / "site" / "boards" / "MidPlan-val.html").read_text()
    assert exported == httpx.get(server.url + "/boards/MidPlan-val.html").text
    chart = (tmp_path / "site" / "boards" / "MidPlan-val.png").read_bytes()
    assert chart[:8] == b"\x89PNG\r\n\x1a\n" and chart == httpx.get(server.url + "/boards/MidPlan-val.png").content
    result = CliRunner().invoke(main, ["leaderboard", "export", str(tmp_path / "site2"), "--db",
                                       str(server.db)])
    assert result.exit_code == 0 and (tmp_path / "site2" / "index.html").is_file()


def test_a_name_that_reads_as_mathtext_is_drawn_as_typed(server, store_and_token, tmp_path):
    """Agent names are anyone's strings: ``$x^{$`` once made the board's chart raise (500 for every
    visitor) and ``leaderboard export`` abort (issue 38)."""
    store, token = store_and_token
    for index, agent in enumerate(("$x^{$", r"$\foo$")):
        assert server.submit(_body("MidPlan", agent, mean=-6 + index, rng_seed=20 + index), token).status_code == 201
    chart = httpx.get(server.url + "/boards/MidPlan-val.png")
    assert chart.status_code == 200 and chart.content[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "site" / "boards" / "MidPlan-val.png") in export_site(store, tmp_path / "site")
    from midbench.leaderboard.curves import curves_png, parse_curves
    assert curves_png(parse_curves(CURVES), "submission of $x^{$")[:8] == b"\x89PNG\r\n\x1a\n"


def test_submit_command_to_a_server_and_to_a_local_store(server, store_and_token, tmp_path):
    _, token = store_and_token
    path = save(made_up_results("MidNav", "scratch", [0], -6), tmp_path / "scratch.json")
    runner = CliRunner()
    result = runner.invoke(main, ["submit", str(path), "--server", server.url, "--token", token])
    assert result.exit_code == 0 and "stored as submission" in result.output, result.output
    result = runner.invoke(main, ["submit", str(path), "--server", server.url, "--token", token])
    assert result.exit_code == 1 and "refused (409)" in result.output
    local = tmp_path / "local.sqlite"
    token_line = runner.invoke(main, ["leaderboard", "add-user", "bob", "--db", str(local)]).output
    assert f"creating the leaderboard store {local}" in token_line  # said before the reference results load
    local_token = token_line.split("user bob: token ")[1].strip()
    assert "creating" not in runner.invoke(main, ["leaderboard", "add-user", "eve", "--db", str(local)]).output
    result = runner.invoke(main, ["submit", str(path), "--db", str(local), "--token", local_token])
    assert result.exit_code == 0, result.output
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    result = runner.invoke(main, ["submit", str(bad), "--db", str(local), "--token", local_token])
    assert result.exit_code == 1 and "lacks the fields" in result.output
    result = runner.invoke(main, ["submit", str(path), "--db", str(local), "--token", "not-a-token"])
    assert result.exit_code == 1 and "the token is not valid" in result.output and "Traceback" not in result.output
    agent = tmp_path / "agent.py"
    agent.write_text("class Agent:\n    def act(self, observation):\n        return 0\n")
    result = runner.invoke(main, ["submit", "--agent", str(agent), "--task", "MidNav", "--db", str(local),
                                  "--token", "not-a-token"])
    assert result.exit_code == 1 and "the token is not valid" in result.output, result.output


def test_a_new_board_starts_with_the_reference_baselines(tmp_path):
    directory = _reference_dir(tmp_path / "reference", tasks=sorted(TASKS))
    reference = sorted(directory.glob("*.json"))
    store = Store(str(tmp_path / "fresh.sqlite"), directory)
    assert len(store.submission_ids()) == len(reference) == 2 * len(TASKS)
    assert Store(str(tmp_path / "fresh.sqlite"), directory).submission_ids() == store.submission_ids()  # once
    assert {(b["task"], b["split"]) for b in store.boards()} == {(task, "val") for task in TASKS}
    assert all(e["user"] == "midbench-baselines" and e["reference"] for b in store.boards() for e in b["entries"])


def test_a_store_starts_from_the_shipped_reference_directory_and_an_empty_one_is_a_board_without_entries(tmp_path):
    """None ship while the reference study study-2.1 runs (baselines/reference/README.md): a store
    from an empty reference directory opens, has no boards, exports its pages and takes submissions,
    ranked by mean return, each board saying that the reference blind has not landed."""
    shipped = sorted(reference_results().glob("*.json"))
    assert len(Store(str(tmp_path / "shipped.sqlite"), reference_results()).submission_ids()) == len(shipped)
    (tmp_path / "empty").mkdir()
    store = Store(str(tmp_path / "empty.sqlite"), tmp_path / "empty")
    assert store.submission_ids() == [] and store.boards() == []
    export_site(store, tmp_path / "site")
    assert (tmp_path / "site" / "index.html").read_text().count("no entries yet") == 2 * len(TASKS)  # val, test
    store.submit(store.add_user("alice"), _body("MidNav", "feature:normal"))
    [entry] = store.board("MidNav", "val")["entries"]
    assert entry["rr_blind"] is None and not entry["reference"]
    assert any("No reference blind entry yet" in n for n in store.board("MidNav", "val")["notes"])


@pytest.mark.parametrize("task", sorted(TASKS))
def test_every_tasks_reference_test_board_is_calibrated_and_tested_against_scratch(task, tmp_path):
    directory = _reference_dir(tmp_path / "reference", agents=(("scratch", -6.5), ("blind", -7.5),
                                                                ("feature:normal", -3.0)), tasks=(task,),
                               splits=("test", "val"))
    boards = {(b["task"], b["split"]): b for b in Store(str(tmp_path / "fresh.sqlite"), directory).boards()}
    assert set(boards) == {(task, "test"), (task, "val")}
    entries = {e["agent"]: e for e in boards[task, "test"]["entries"]}
    assert set(entries) == {"scratch", "blind", "feature:normal"}
    metric = TASKS[task].metrics[0]
    for agent, entry in entries.items():
        assert entry[metric] is not None and entry["rr_blind"] is not None, agent
        assert (entry["p_value"] is None) == (agent == "scratch"), agent


def test_serve_says_where_it_listens_and_logs_each_request(tmp_path):
    port, log = free_port(), tmp_path / "serve.log"
    with log.open("w") as out:
        process = subprocess.Popen([sys.executable, "-m", "midbench.cli", "leaderboard", "serve", "--db",
                                    str(tmp_path / "board.sqlite"), "--port", str(port)], stdout=out,
                                   stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.time() + 60
        while time.time() < deadline and "GET /index.html" not in log.read_text():
            try:
                httpx.get(f"http://127.0.0.1:{port}/index.html", timeout=1)
            except httpx.HTTPError:
                pass
            time.sleep(0.3)
        text = log.read_text()
        assert f"MidBench leaderboard on http://127.0.0.1:{port}/" in text
        # the shipped reference directory (none ship while study-2.1 runs): said when it holds no results
        assert ("no reference results in " in text) == (not list(reference_results().glob("*.json"))), text
        assert "GET /index.html" in text and "200" in text
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()


@BOTH_DATABASES
def test_concurrent_add_user_of_one_name_gives_one_user_and_clean_errors(board_db):
    db = board_db
    Store(db)

    def add(_):
        try:
            return Store(db).add_user("bob")
        except ValueError as error:
            return str(error)

    with ThreadPoolExecutor(8) as pool:
        outcomes = list(pool.map(add, range(8)))
    assert sum("exists already" in o for o in outcomes) == 7 and len(set(outcomes)) == 2

    def add_look_alike(name):  # one name up to case: one user, however the eight race
        try:
            return Store(db).add_user(name)
        except ValueError as error:
            return "refused" if "looks like" in str(error) else str(error)

    with ThreadPoolExecutor(8) as pool:
        outcomes = list(pool.map(add_look_alike, ["dave", "Dave", "DAVE", "dAve", "daVe", "davE", "DaVe", "DAvE"]))
    assert outcomes.count("refused") == 7


@BOTH_DATABASES
def test_tokens_can_be_rotated_and_revoked_and_names_are_plain_ascii(board_db):
    db = board_db
    runner = CliRunner()
    old = runner.invoke(main, ["leaderboard", "add-user", "carol", "--db", db]).output.split("token ")[1].strip()
    body = _body("MidPlan", "agent_c")
    rotated = runner.invoke(main, ["leaderboard", "rotate-token", "carol", "--db", db])
    assert rotated.exit_code == 0, rotated.output
    new = rotated.output.split("new token ")[1].strip()
    store = Store(db)
    with pytest.raises(SubmissionError, match="not valid"):
        store.submit(old, body)
    assert store.submit(new, body) > 0
    assert runner.invoke(main, ["leaderboard", "revoke-user", "carol", "--db", db]).exit_code == 0
    with pytest.raises(SubmissionError, match="not valid"):
        store.submit(new, _body("MidPlan", "agent_d"))
    assert [e["agent"] for e in store.board("MidPlan", "val")["entries"] if e["user"] == "carol"] == ["agent_c"]
    missing = runner.invoke(main, ["leaderboard", "revoke-user", "nobody", "--db", db])
    assert missing.exit_code == 1 and "there is no user 'nobody'" in missing.output
    with pytest.raises(ValueError, match="ASCII letters"):
        store.add_user("\u0455cratch")
    for look_alike, existing in (("Carol", "carol"), ("caro1", "carol"), ("midbench_baselines", "midbench-baselines")):
        with pytest.raises(ValueError, match=f"looks like the existing user '{existing}'"):
            store.add_user(look_alike)
    assert store.add_user("carole")


CURVES = "frames,split,mean_return,episodes\n0,test,-9.5,8\n1024,train,-8.0,12\n1024,test,-7.5,8\n2048,train,-6.0,15\n"


def _submit_and_find(server, token, tmp_path, agent: str, rng_seed: int, *options: str, said: str) -> dict:
    """`midbench submit` a made-up MidNav val entry with an attachment option; its board entry."""
    path = save(made_up_results("MidNav", agent, [0, 1, 2], -5, rng_seed=rng_seed), tmp_path / f"{rng_seed}.json")
    result = CliRunner().invoke(main, ["submit", str(path), "--server", server.url, "--token", token, *options])
    assert result.exit_code == 0 and f"with its {said}" in result.output, result.output
    return next(e for e in httpx.get(server.url + "/api/boards/MidNav/val").json()["entries"] if e["agent"] == agent)


def test_learning_curves_attached_to_an_entry(server, store_and_token, tmp_path):
    store, token = store_and_token
    curves = tmp_path / "curves.csv"
    curves.write_text(CURVES)
    entry = _submit_and_find(server, token, tmp_path, "with_curves", 11, "--curves", str(curves), said="curves")
    assert entry["curves"]
    png = httpx.get(server.url + f"/submissions/{entry['id']}-curves.png")
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    page = httpx.get(server.url + f"/submissions/{entry['id']}.html").text
    assert 'id="curves-chart"' in page and "attached by the submitter" in page
    assert f'submissions/{entry["id"]}.html#curves' in httpx.get(server.url + "/boards/MidNav-val.html").text
    attach = lambda body, who: httpx.post(server.url + f"/api/submissions/{entry['id']}/curves",  # noqa: E731
                                          content=body, headers={"Authorization": f"Bearer {who}"})
    bad = attach(b"frames,split\n1,train\n", token)
    assert bad.status_code == 422 and "header" in bad.json()["error"]
    back = attach(CURVES.replace("2048,train", "10,train").encode(), token)
    assert back.status_code == 422 and "go back" in back.json()["error"]
    huge = attach(CURVES.replace("2048,train", "9" * 4000 + ",train").encode(), token)  # once stored, then a 500
    assert huge.status_code == 422 and "at most" in huge.json()["error"]
    other = store.add_user("mallory")
    assert attach(CURVES.encode(), other).status_code == 403  # only the entry's submitter
    assert httpx.post(server.url + "/api/submissions/999999/curves", content=CURVES,
                      headers={"Authorization": f"Bearer {token}"}).status_code == 404
    written = export_site(store, tmp_path / "site")
    assert tmp_path / "site" / "submissions" / f"{entry['id']}-curves.png" in written


def _as_a_schema_5_store_held_it(db: Path, submission: int, collisions_bumped: bool = False) -> None:
    """Seed 1 of a stored submission made seed 0's records again (``collisions_bumped``: the same scores
    with other records), and the store taken back to schema 5, before it refused such seeds."""
    with sqlite3.connect(db) as connection:
        document, metrics = (json.loads(v) for v in connection.execute(
            "SELECT document, metrics FROM submissions WHERE id = ?", (submission,)).fetchone())
        again = [{**e, "seed": 1} for e in document["episodes"] if e["seed"] == 0]
        if collisions_bumped:
            again = [{**e, "collisions": e["collisions"] + 1 if e["collisions"] < e["length"] else e["collisions"] - 1}
                     for e in again]
        document["episodes"] = [e for e in document["episodes"] if e["seed"] != 1] + again
        metrics["1"] = metrics["0"]
        connection.execute("UPDATE submissions SET document = ?, metrics = ? WHERE id = ?",
                           (json.dumps(document), json.dumps(metrics), submission))
        connection.execute("DROP TABLE IF EXISTS one_sample")
        connection.execute("UPDATE meta SET value = '5' WHERE key = 'schema_version'")


def test_an_entry_stored_before_the_seed_check_whose_seeds_are_one_sample_is_never_tested(tmp_path):
    """Submissions a schema-5 store took before it refused seeds that are one sample: on opening, the
    one whose seed 1 is seed 0's records again is noted and shown after the others, untested; the one
    whose seed 1 scores the same on every episode with other records (collisions) stays an entry."""
    db = tmp_path / "before.sqlite"
    store = Store(str(db), _reference_dir(tmp_path / "reference"))
    token = store.add_user("erin")
    store.submit(token, _body("MidNav", "feature:normal", mean=-5.5, rng_seed=2))
    ids = {name: store.submit(token, _body("MidNav", name, mean=-2.0, rng_seed=5 + k))
           for k, name in enumerate(("cloned", "twin"))}
    _as_a_schema_5_store_held_it(db, ids["cloned"])
    _as_a_schema_5_store_held_it(db, ids["twin"], collisions_bumped=True)
    reopened = Store(str(db))
    entries = reopened.board("MidNav", "val")["entries"]
    cloned, twin = (next(e for e in entries if e["id"] == ids[name]) for name in ("cloned", "twin"))
    assert cloned["rank"] == len(entries) and cloned["p_value"] is None and not cloned["significant"]
    note = "seeds 0 and 1 are the same episodes, record for record: one sample, not tested"
    assert cloned["note"] == note and reopened.submission(ids["cloned"])["set_apart"] == note
    assert note in submission_page(reopened.submission(ids["cloned"]))
    assert cloned["rr_blind"] is not None  # shown beside the others
    assert twin["significant"] and all(e["note"] == "" for e in entries if e is not cloned)
    assert _rows(str(db), "SELECT submission_id FROM one_sample") == [(ids["cloned"],)]
    # a stored reference blind whose seeds are one sample calibrates nothing: set apart like any entry
    blind = next(e["id"] for e in entries if e["agent"] == "blind")
    _as_a_schema_5_store_held_it(db, blind)
    board = Store(str(db)).board("MidNav", "val")
    assert board["calibration"] is None
    assert board["notes"][0] == f"The reference blind entry (#{blind}) is set apart: {note}; fix the reference results."
    assert board["notes"][1].startswith("No reference blind entry yet")
    assert next(e for e in board["entries"] if e["id"] == blind)["note"] == note


def test_a_schema_1_store_gains_the_tables_it_lacks_when_opened(tmp_path):
    """Curves, encoders, jobs and fingerprints; the older entries' episodes are digested, so their
    copies under other seed labels are duplicates too."""
    db = tmp_path / "old.sqlite"
    store = Store(str(db))
    token = store.add_user("dave")
    body = _body("MidPlan", "old_entry")
    submission = store.submit(token, body)
    with sqlite3.connect(db) as connection:  # what a MidBench of schema 1 left behind
        for table in ("curves", "encoders", "jobs", "fingerprints", "one_sample"):
            connection.execute(f"DROP TABLE {table}")
        connection.execute("UPDATE meta SET value = '1' WHERE key = 'schema_version'")
    reopened = Store(str(db))
    assert reopened.curves(submission) is None and reopened.submission(submission)["agent"] == "old_entry"
    assert reopened.encoder(submission) is None
    with sqlite3.connect(db) as connection:
        assert connection.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone() == ("6",)
        assert connection.execute("SELECT count(*) FROM jobs").fetchone() == (0,)
        assert connection.execute("SELECT submission_id FROM fingerprints").fetchall() == [(submission,)]
    document = json.loads(body)
    copy = {**document, "seeds": [5, 6, 7], "episodes": [{**e, "seed": e["seed"] + 5} for e in document["episodes"]]}
    copy["checksum"] = checksum(copy)
    with pytest.raises(SubmissionError, match="submitted already") as refused:
        reopened.submit(token, json.dumps(copy).encode())
    assert refused.value.status == 409


EXAMPLE_ENCODER = Path(__file__).resolve().parents[1] / "examples" / "encoders" / "small_cnn.py"


def test_an_encoder_card_attached_to_an_encoder_entry(server, store_and_token, tmp_path):
    store, token = store_and_token
    entry = _submit_and_find(server, token, tmp_path, "encoder:small_cnn", 12, "--encoder", str(EXAMPLE_ENCODER),
                             said="encoder card")
    assert entry["encoder"] == {"name": "small_cnn", "parameters": 25424}
    assert "25,424 parameters" in httpx.get(server.url + "/boards/MidNav-val.html").text
    page = httpx.get(server.url + f"/submissions/{entry['id']}.html").text
    assert "described by the submitter" in page and "32 x 8 x 8" in page and "25,424" in page
    card = store.encoder(entry["id"])
    assert len(card["sha256"]) == 64 and card["resolution"] == 64
    attach = lambda body, who: httpx.post(server.url + f"/api/submissions/{entry['id']}/encoder",  # noqa: E731
                                          content=body, headers={"Authorization": f"Bearer {who}"})
    assert attach(json.dumps(card).encode(), token).status_code == 201  # replacing one's own card
    renamed = attach(json.dumps({**card, "name": "resnet"}).encode(), token)
    assert renamed.status_code == 422 and "describes 'encoder:resnet'" in renamed.json()["error"]
    bad = attach(json.dumps({**card, "parameters": -1, "sha256": "xyz"}).encode(), token)
    assert bad.status_code == 422 and "parameters" in bad.json()["error"] and "sha256" in bad.json()["error"]
    assert attach(b"[1, 2]", token).status_code == 422
    assert attach(json.dumps(card).encode(), store.add_user("mallory")).status_code == 403
    other = save(made_up_results("MidNav", "not_an_encoder", [0, 1, 2], -5, rng_seed=13), tmp_path / "o.json")
    refused = CliRunner().invoke(main, ["submit", str(other), "--server", server.url, "--token", token,
                                        "--encoder", str(EXAMPLE_ENCODER)])
    assert refused.exit_code == 1 and "the entry is agent 'not_an_encoder'" in refused.output  # nothing sent
    board = httpx.get(server.url + "/api/boards/MidNav/val").json()
    assert not any(e["agent"] == "not_an_encoder" for e in board["entries"])


LONG_NAMES = ("encoder:my_resnet18_pretrained_on_imagenet@128px", "feature:segment_unsup25d", "random_set:k3:s12",
              "max_coverage:k4", "feature:depth_euclidean", "random_projection", "random_actions")
# Every place a name's rendered text wraps comes right after one of its separators, never inside a word.
WRAPS_INSIDE_WORDS = """
const inside = [];
for (const cell of document.querySelectorAll("#board td.name a, #board td.user")) {
  const walker = document.createTreeWalker(cell, NodeFilter.SHOW_TEXT);
  let previous = null;
  for (let node = walker.nextNode(); node; node = walker.nextNode()) {
    for (let i = 0; i < node.length; i++) {
      const range = document.createRange(); range.setStart(node, i); range.setEnd(node, i + 1);
      const box = range.getClientRects()[0];
      if (!box || !node.data[i].trim()) { previous = null; continue; }
      if (previous && box.top > previous.top + 2 && !":_@/.-".includes(previous.character)) {
        inside.push(cell.textContent.trim());
      }
      previous = {top: box.top, character: node.data[i]};
    }
  }
}
return inside;"""


def _long_named_board(tmp_path, task: str, blind_mean: float) -> Path:
    """A board of every column a val board has (reference scratch and blind, RR_blind, tests, an
    encoder card) with long agent and user names, exported as the static site."""
    store = Store(str(tmp_path / f"{task}.sqlite"), _reference_dir(tmp_path / f"reference-{task}", tasks=(task,),
                  agents=(("scratch", blind_mean + 1), ("blind", blind_mean))))
    token = store.add_user("alice_the_long_named_submitter")
    for offset, agent in enumerate(LONG_NAMES):
        store.submit(token, _body(task, agent, seeds=(0, 1, 2, 3, 4), mean=blind_mean + 4 - offset))
    export_site(store, tmp_path / f"site-{task}")
    return tmp_path / f"site-{task}" / "boards" / f"{task}-val.html"


def test_the_board_fits_1400_pixels_and_breaks_names_only_between_their_parts(tmp_path):
    page = _long_named_board(tmp_path, "MidNav", -6.0)
    with _browser() as driver:  # 1,400 px wide
        driver.get(page.as_uri())
        width = driver.execute_script("return window.innerWidth")
        assert driver.execute_script("return document.documentElement.scrollWidth") <= width
        assert driver.execute_script("return document.getElementById('board').getBoundingClientRect().right") <= width
        assert driver.execute_script(WRAPS_INSIDE_WORDS) == []
        headers = driver.execute_script("return Array.from(document.querySelectorAll('#board th'), h => h.textContent)")
        assert len(headers) == 15 and "seeds" in headers and "note" in headers
        assert not driver.find_elements("id", "unstable")


def test_a_board_whose_blind_is_near_r_min_says_so_and_charts_mean_returns(tmp_path, monkeypatch):
    """MidPlan's blind near its floor (-20): RR_blind would magnify noise and, below the floor, give
    the worst agents the longest bars; the board says so at the top and its chart shows returns."""
    import midbench.plots

    _long_named_board(tmp_path, "MidNav", -6.0)
    page = _long_named_board(tmp_path, "MidPlan", -19.8)
    text = page.read_text()
    assert text.index('id="unstable"') < text.index('id="chart"') < text.index('id="board"')
    drawn = []
    monkeypatch.setattr(midbench.plots, "_save", lambda fig, path: drawn.append(fig.axes[0]))
    board = Store(str(tmp_path / "MidPlan.sqlite")).board("MidPlan", "val")
    assert board["rr_unstable"] and not Store(str(tmp_path / "MidNav.sqlite")).board("MidNav", "val")["rr_unstable"]
    from midbench.leaderboard.pages import board_chart

    board_chart(board)
    axes = drawn[0]
    assert axes.get_xlabel().startswith("mean return")
    ends = [bar.get_x() + bar.get_width() for bar in axes.patches]  # the bars from the bottom up
    assert ends == pytest.approx([e["mean_return"] for e in board["entries"][::-1]])  # each at its mean return
    assert {bar.get_x() for bar in axes.patches} == {TASKS["MidPlan"].r_min}
    assert "unstable" in axes.get_title()


def test_a_local_store_takes_partial_results_marked_and_ranked_after_complete_ones(tmp_path):
    """The encoder flow's smoke test (`sweep --quick`, `merge-results --allow-partial`) ends on a local
    board: the partial entry is stored only when asked, marked, ranked after every complete entry
    whatever its return, and tested against nothing; a server is never sent one."""
    store_path = tmp_path / "local.sqlite"
    store = Store(str(store_path), _reference_dir(tmp_path / "reference", tasks=("MidNav",)))
    token = store.add_user("alice")
    complete = made_up_results("MidNav", "feature:normal", [0, 1, 2], -5.0)
    partial = made_up_results("MidNav", "encoder:mine", [0, 1, 2], 5.0)
    first_three = {}
    for building, episode_id in expected_episodes("MidNav", "val"):
        first_three.setdefault(building, []).append(episode_id)
    kept = {(b, i) for b, ids in first_three.items() for i in ids[:3]}  # 9 of each seed's 120 episodes
    partial.episodes = [e for e in partial.episodes if (e["building"], e["episode_id"]) in kept]
    partial_file, complete_file = tmp_path / "mine_partial.json", tmp_path / "normal.json"
    save(partial, partial_file)
    save(complete, complete_file)
    with pytest.raises(SubmissionError, match="missing"):
        store.submit(token, partial_file.read_bytes())
    store.submit(token, complete_file.read_bytes())
    refused = CliRunner().invoke(main, ["submit", str(partial_file), "--server", "http://127.0.0.1:9", "--token", token,
                                        "--allow-partial"])
    assert refused.exit_code == 2 and "a server takes complete results only" in refused.output
    taken = CliRunner().invoke(main, ["submit", str(partial_file), "--db", str(store_path), "--token", token,
                                      "--allow-partial"])
    assert taken.exit_code == 0, taken.output
    entries = Store(str(store_path)).board("MidNav", "val")["entries"]
    assert [e["agent"] for e in entries] == ["feature:normal", "scratch", "blind", "encoder:mine"]
    mine = entries[-1]
    assert mine["note"].startswith("partial: 9 of 120 episodes") and mine["rr_blind"] > entries[0]["rr_blind"]
    assert mine["p_value"] is None and not mine["significant"] and entries[0]["p_value"] is not None
