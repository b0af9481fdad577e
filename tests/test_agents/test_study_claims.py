"""Study claims (agents.study_claims): exclusive, released by their owner, stale when their process is gone
(dead, reused pid, earlier boot, malformed file), never won twice in a race; preset runs hold one too."""

from __future__ import annotations

import json
import socket

import pytest

from agents.gridworld import GridRunSpec
from agents.study_claims import claim_next, release


def _specs():
    return [GridRunSpec(seed=s, epochs=2) for s in range(3)]


def test_claims_are_exclusive_and_released(tmp_path):
    specs = _specs()
    a, b = claim_next(tmp_path, specs), claim_next(tmp_path, specs)
    assert (a.seed, b.seed) == (0, 1)
    release(tmp_path, a)
    assert claim_next(tmp_path, specs).seed == 0  # released, not finished: claimable again
    assert claim_next(tmp_path, specs).seed == 2
    assert claim_next(tmp_path, specs) is None


def test_a_dead_workers_claim_is_taken_over_and_finished_runs_are_skipped(tmp_path):
    specs = _specs()
    dead = tmp_path / specs[0].run_name
    dead.mkdir()
    (dead / "claim").write_text(json.dumps({"pid": 2**22 + 12345, "host": socket.gethostname()}))
    done = tmp_path / specs[1].run_name
    done.mkdir()
    (done / "metrics.csv").write_text("epoch,score\n1,0\n2,0\n")
    (done / "history.pt").write_bytes(b"x")
    assert claim_next(tmp_path, specs).seed == 0  # the pid does not exist
    assert claim_next(tmp_path, specs).seed == 2  # seed 1 finished its 2 epochs


def test_other_hosts_claims_are_respected(tmp_path):
    specs = _specs()[:1]
    d = tmp_path / specs[0].run_name
    d.mkdir()
    (d / "claim").write_text(json.dumps({"pid": 1, "host": "another-machine"}))
    assert claim_next(tmp_path, specs) is None


def _claim_of(spec, out, owner):
    d = out / spec.run_name
    d.mkdir(parents=True, exist_ok=True)
    (d / "claim").write_text(json.dumps(owner))


def test_claims_of_reused_pids_earlier_boots_and_malformed_files_are_stale(tmp_path):
    from agents.study_claims import _me

    specs = [GridRunSpec(seed=s, epochs=2) for s in range(5)]
    me = _me()
    _claim_of(specs[0], tmp_path, {**me, "start_ticks": me["start_ticks"] + 1})  # our pid, another process
    _claim_of(specs[1], tmp_path, {**me, "boot_id": "an-earlier-boot"})
    _claim_of(specs[2], tmp_path, None)
    _claim_of(specs[3], tmp_path, {"pid": None, "host": me["host"]})
    _claim_of(specs[4], tmp_path, {"pid": 0, "host": me["host"]})  # kill(0, 0) would signal our own group
    assert [claim_next(tmp_path, specs).seed for _ in range(5)] == [0, 1, 2, 3, 4]  # no crash, all taken over
    assert claim_next(tmp_path, specs) is None  # now ours: alive


def test_release_leaves_another_processs_claim(tmp_path):
    spec = _specs()[0]
    _claim_of(spec, tmp_path, {"pid": 1, "host": socket.gethostname()})  # init: alive
    release(tmp_path, spec)
    assert (tmp_path / spec.run_name / "claim").exists()
    assert claim_next(tmp_path, [spec]) is None


def _claim_all(out, specs, queue, barrier):
    got = []
    while (spec := claim_next(out, specs)) is not None:
        got.append(spec.seed)
    queue.put(got)
    barrier.wait()  # stay alive (claims held) until every worker is done claiming


def test_racing_workers_never_win_the_same_stale_claim(tmp_path):
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    specs = [GridRunSpec(seed=s, epochs=2) for s in range(24)]
    for spec in specs:  # every run starts with a dead worker's claim: the take-over path
        _claim_of(spec, tmp_path, {"pid": 2**22 + 12345, "host": socket.gethostname()})
    queue, barrier = ctx.Queue(), ctx.Barrier(4)
    procs = [ctx.Process(target=_claim_all, args=(tmp_path, specs, queue, barrier)) for _ in range(4)]
    for p in procs:
        p.start()
    won = [queue.get(timeout=60) for _ in procs]
    for p in procs:
        p.join(timeout=60)
    flat = [s for w in won for s in w]
    assert sorted(flat) == list(range(24))  # each run claimed by exactly one worker


def test_a_preset_run_refuses_a_directory_a_live_worker_trains(tmp_path):
    from agents.study_claims import holding

    spec = _specs()[0]
    _claim_of(spec, tmp_path, {"pid": 1, "host": socket.gethostname()})
    with pytest.raises(RuntimeError, match="being trained by another process"):
        with holding(tmp_path, spec):
            pass
    other = _specs()[1]
    with holding(tmp_path, other):
        assert claim_next(tmp_path, [other]) is None  # held for the duration
    assert not (tmp_path / other.run_name).exists()  # a start that wrote nothing (refused) leaves no directory
    with holding(tmp_path, other):
        (tmp_path / other.run_name / "spec.json").write_text("{}")
    assert not (tmp_path / other.run_name / "claim").exists() and (tmp_path / other.run_name / "spec.json").exists()
