"""The time left on a machine unlike the estimates': the probe's scaling, how fast the line learns
a uniformly slower machine, the range it shows while unsure, shared cores, and the study's
estimate functions against the typed profile (no timing: hand-moved clocks, a seeded probe)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from graftbench.engine import speed
from graftbench.engine.progress import IN_PROCESS_OVERHEAD_S, NODE_OVERHEAD_S, Discard, Progress
from graftbench.engine.speed import Speed, Work

REF = {"matmul": 80.0, "matmul_bf16": 2.0, "conv": 40.0, "copy": 10.0, "python": 40.0}


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_work_is_divided_by_the_machines_speed_of_each_kind():
    fast, slow = Speed(REF, cores=2), Speed({k: v / 2.4 for k, v in REF.items()}, cores=2)
    work = Work(matmul=800.0, conv=40.0, copy=10.0, python=40.0, fixed_s=2.0)
    assert fast.seconds(work) == pytest.approx(2.0 + 10 + 1 + 1 + 1)
    assert slow.seconds(work) == pytest.approx(2.0 + 2.4 * 13)  # fixed seconds do not scale
    # two intra-op threads speed up the arithmetic, not the interpreter or memory-bound work
    assert fast.seconds(work.on(2)) == pytest.approx(2.0 + 11 / 2**speed.THREAD_EXPONENT + 2)
    assert Speed(REF, cores=1).seconds(work.on(2)) == fast.seconds(work)  # one core: no second thread
    assert fast.seconds(7.5) == 7.5  # a plain number is seconds, as before


def test_the_probe_is_cached_per_machine_in_the_store(tmp_path, monkeypatch):
    calls = []

    def fake_probe():
        calls.append(1)
        return Speed(REF, "host", "now", 2)

    monkeypatch.setattr(speed, "probe", fake_probe)
    monkeypatch.setattr(speed, "_CACHE", {})
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "home-cache"))
    first = speed.machine(tmp_path)
    (cached,) = (tmp_path / "machine").glob("probe-*.json")
    assert json.loads(cached.read_text())["rates"] == REF
    monkeypatch.setattr(speed, "_CACHE", {})  # a new process: read from the store, no probe
    assert speed.machine(tmp_path).rates == first.rates and len(calls) == 1
    monkeypatch.setattr(speed, "_CACHE", {})  # a fresh store on the same machine: the user's cache
    assert speed.machine(tmp_path / "other-store").rates == first.rates and len(calls) == 1
    speed.machine(tmp_path, refresh=True)
    assert len(calls) == 2


def _chain_run(truth_factor: float, first: dict[str, float], workers: int = 1):
    """Replay a run of `first`'s nodes one after another, each taking truth_factor x its estimate;
    (share done, said left, truly left) after each node."""
    clock = Clock()
    p = Progress(first, workers=workers, out=Discard(), clock=clock, basis="", cores=workers)
    order = list(first)
    p.follow({label: order[i - 1 : i] for i, label in enumerate(order)})
    end = sum(truth_factor * s for s in first.values())
    out = []  # (share done, said left, truly left, (spread, the line))
    for label in order:
        p.started([label])
        clock.now += truth_factor * first[label]
        p.finished(label)
        if p.estimates:
            out.append((p.share_done(), p.left_s(), end - clock.now, (p.spread(), p.line())))
    return out


@pytest.mark.parametrize("factor", [2.4, 3.0, 1 / 2.4, 1 / 3.0])
def test_a_uniformly_slower_or_faster_machine_is_learnt_by_10_percent_of_the_work(factor):
    """The issue's case: the guesses right for another machine, this one 2.4x slower throughout,
    and no probe to say so -- and the same 2.4-3x the other way; 30 nodes of 6 stages. After the
    first 10% of the work the line must be within 15% (the earlier prior of 1,000 estimated seconds
    was 46% short there; a ratio shrunk toward 1 arithmetically, not in log space, was 36% long on
    a 2.5x faster machine)."""
    first = {f"{stage}[{i}]": 10.0 + 5 * i for stage in ("a", "b", "c", "d", "e", "f") for i in range(5)}
    lines = _chain_run(factor, first)
    past = [(share, said, truth) for share, said, truth, _ in lines if share >= 0.10]
    share, said, truth = past[0]
    assert abs(said - truth) / truth <= 0.15, (share, said, truth)
    # and it stays there while at least 10% of the run is left
    end = factor * sum(first.values())
    assert all(abs(s - t) / t <= 0.15 for _, s, t in past if t >= 0.1 * end)


def test_the_line_shows_a_range_while_unsure_and_drops_it_once_sure():
    first = {f"train[{i}]": 10.0 for i in range(40)}
    lines = _chain_run(1.0, first)
    (early_spread, early_line), (late_spread, late_line) = lines[0][3], lines[-5][3]
    assert early_spread > 0.1 and late_spread < 0.1
    # the early line shows a range around its estimate, "~6m30s left (5m00s-8m27s)"; the late one
    # the estimate alone; both keep the "~X left" that bench/smoke_matrix.py reads
    assert "left (" in early_line and "left (" not in late_line
    p = Progress(first, workers=1, out=Discard(), clock=Clock(), basis="", cores=1)
    # 400 s of work and 40 x 0.05 s between nodes (one worker: they run in this process)
    assert "~6m42s left (4m49s-9m19s)" in p.line()


def test_the_first_line_says_which_speed_the_guesses_assume(tmp_path):
    import io

    out = io.StringIO()
    p = Progress({"a": 5.0}, workers=1, out=out, clock=Clock(), basis="time left: first guesses at X", cores=1)
    p.started(["a"])
    p.finished("a")
    assert out.getvalue().splitlines()[0] == "time left: first guesses at X"


def test_more_workers_than_cores_share_them():
    p = Progress({"a": 10.0, "b": 10.0}, workers=2, out=Discard(), clock=Clock(), basis="", cores=1)
    assert p.share(["a", "b"]) == 0.5 and p.share(["a"]) == 1.0
    assert p.left_s() == pytest.approx(2 * (10.0 + 0.5))  # both side by side, each at half a core


def test_a_nodes_demand_is_its_threads_within_the_cores_or_its_child_processes():
    """The cores a node occupies are those `Speed.seconds` assumed it ran on."""
    assert speed.demand(Work(matmul=1.0).on(2), cores=2) == 2.0
    assert speed.demand(Work(matmul=1.0).on(2), cores=0.8) == 1.0  # its seconds are one thread's
    assert speed.demand(Work(python=1.0).side_by_side(2), cores=0.8) == 2.0  # two processes all the same
    assert (Work(python=1.0).side_by_side(2) + Work(copy=1.0)).processes == 2
    assert speed.demand(12.0, cores=2) == 1.0  # a plain number of seconds


def test_a_node_of_two_child_processes_takes_two_cores():
    """Two cores: `fetch` generates two suites in two child processes (demand 2) beside a one-core
    `latency`. Side by side they want 3 cores, so both run at 2/3 until `latency` is done; counted
    as one core each they would not slow at all."""
    clock = Clock()
    estimates, demand = {"fetch": 30.0, "latency": 10.0}, {"fetch": 2.0}
    p = Progress(estimates, workers=2, out=Discard(), clock=clock, basis="", cores=2, demand=demand)
    assert p.share(["fetch", "latency"]) == pytest.approx(2 / 3)
    # latency's 10.5 s (with a node's overhead) at 2/3, then fetch's last 19.5 s alone
    assert p.left_s() == pytest.approx(10.5 * 1.5 + (30.5 - 10.5))
    p.started(["fetch", "latency"])
    clock.now = 15.0
    p.finished("latency")
    assert p.measured["latency"] == pytest.approx(10.0)  # 15 s at 2/3 of the speed it assumed
    assert p.share(["fetch"]) == 1.0


def test_a_node_that_runs_alone_is_not_slowed_by_the_other_worker():
    """One core, two workers: `a` (10 s) then `b` (10 s) after it. Alone, `a` runs at a whole core;
    a static workers/cores stretch would say 40 s where the run takes 20."""
    clock = Clock()
    p = Progress({"a": 10.0, "b": 10.0}, workers=2, out=Discard(), clock=clock, basis="", cores=1)
    p.follow({"a": [], "b": ["a"]})
    assert p.left_s() == pytest.approx(20.0 + 1.0)
    p.started(["a"])
    clock.now = 10.0
    p.finished("a")
    assert p.measured["a"] == pytest.approx(10.0)  # at a whole core: the estimate was right
    assert p.left_s() == pytest.approx(10.0 + 0.5)


def test_measured_seconds_count_the_share_of_a_core_a_node_had():
    """Two nodes on one core side by side for 10 s, then `b` alone for 5 s more: `a` had 5 s of a
    core, `b` 10."""
    clock = Clock()
    p = Progress({"a": 5.0, "b": 10.0}, workers=2, out=Discard(), clock=clock, basis="", cores=1)
    p.started(["a", "b"])
    clock.now = 10.0
    p.finished("a")
    clock.now = 15.0
    p.finished("b")
    assert p.measured == pytest.approx({"a": 5.0, "b": 10.0})
    assert p.ratios()[0] == pytest.approx(1.0)


def _cgroup(tmp_path: Path, proc_line: str, files: dict[str, str]) -> tuple[Path, Path]:
    root, proc = tmp_path / "cgroup", tmp_path / "proc"
    proc.mkdir()
    (proc / "cgroup").write_text(proc_line + "\n")
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    return root, proc


@pytest.mark.parametrize(
    "proc_line, files, cores",
    [
        # v2: the process's own cgroup unlimited, its parent at 0.7 of a core
        ("0::/job/step", {"job/cpu.max": "70000 100000\n", "job/step/cpu.max": "max 100000\n"}, 0.7),
        # v1 (cpu controller, as on this development machine): 1.5 cores
        (
            "1:cpu,cpuacct:/slow",
            {"cpu,cpuacct/slow/cpu.cfs_quota_us": "150000", "cpu,cpuacct/slow/cpu.cfs_period_us": "100000"},
            1.5,
        ),
        # v1 with no quota (-1): the affinity alone
        ("1:cpu:/", {"cpu/cpu.cfs_quota_us": "-1", "cpu/cpu.cfs_period_us": "100000"}, None),
    ],
)
def test_a_cgroup_cpu_quota_limits_the_usable_cores(tmp_path, proc_line, files, cores):
    import os

    affinity = float(len(os.sched_getaffinity(0)))
    root, proc = _cgroup(tmp_path, proc_line, files)
    assert speed.usable_cores(root, proc) == (min(affinity, cores) if cores else affinity)


def test_a_quota_of_a_fraction_of_a_core_stretches_two_workers():
    """0.7 of a core shared by two workers: each node runs at 0.35 of a core."""
    p = Progress({"a": 10.0, "b": 10.0}, workers=2, out=Discard(), clock=Clock(), basis="", cores=0.7)
    assert p.left_s() == pytest.approx(2 * 10.5 / 0.7)
    assert Speed(REF, cores=0.7).seconds(Work(matmul=80.0).on(2)) == pytest.approx(1.0)  # no second thread


# ---- the study's estimates against the typed profile -----------------------------------------------
ROOT = Path(__file__).resolve().parents[2]


def _node_seconds(profile: str, rates: dict | None = None) -> dict[str, float]:
    import tempfile

    from graftbench.engine.nodes import load_object
    from graftbench.engine.workspace import Workspace
    from stages.estimates import REFERENCE

    ws = Workspace(ROOT, profile, store_root=Path(tempfile.mkdtemp()))
    sp = Speed(rates or REFERENCE, cores=2)
    out = {}
    for name in ws.pipeline.order():
        fn = load_object(ws.pipeline.stages[name].estimate, ws.root, "estimate")
        for node in ws.nodes[name]:
            out[node.label] = speed.first_estimate(fn, node.cell, ws.profile.typed, None, speed=sp)
    return out


def test_every_shipped_profile_is_estimated_from_its_typed_config():
    for profile in ("tour", "smoke", "calibration", "rehearsal", "paper"):
        seconds = _node_seconds(profile)
        assert seconds and all(s > 0 for s in seconds.values()), profile


def test_the_estimates_scale_with_the_probed_speed():
    fast = _node_seconds("tour")
    slow = _node_seconds("tour", {k: v / 2.4 for k, v in __import__("stages.estimates").estimates.REFERENCE.items()})
    ratio = sum(slow.values()) / sum(fast.values())
    assert 2.2 < ratio < 2.4  # all but the fixed seconds (process starts) scale


def test_the_rehearsals_shares_follow_its_sizes():
    """The issue's rehearsal: its features (five-episode stand-ins, 15 window starts a suite) were
    guessed at 40% of the run and took 35 s of 1,057; its training at real widths took most of it."""
    s = _node_seconds("rehearsal")
    total = sum(s.values())
    by_stage = {}
    for label, v in s.items():
        by_stage[label.split("[")[0]] = by_stage.get(label.split("[")[0], 0) + v
    assert by_stage["features"] / total < 0.06
    assert by_stage["train"] / total > 0.5
    # the smoke profile's features are the other way round: 744-816 SigLIP-B/DINOv2-S images a cache
    smoke = _node_seconds("smoke")
    feats = [v for k, v in smoke.items() if k.startswith("features[") and "siglip" in k]
    assert all(60 < v < 130 for v in feats)


def test_the_planner_divides_an_estimates_work_by_the_stores_probe(toy, monkeypatch):
    """pipeline.yaml `estimate` returning a Work: the planner's first estimate is it over the probe
    cached in the store (no probe runs), and the progress line's first line names that speed."""
    import copy
    import io

    from tests.engine.conftest import PIPELINE

    toy.write(
        "toystages/estimates.py",
        """
        from graftbench.engine.speed import Work

        REFERENCE = {"matmul": 90.0, "python": 50.0}

        def square_s(cell, cfg):
            return Work(matmul=100.0 * cell["x"], fixed_s=1.0)
        """,
    )
    pipeline = copy.deepcopy(PIPELINE)
    pipeline["stages"]["square"]["estimate"] = "toystages.estimates:square_s"
    toy.set_pipeline(pipeline)
    monkeypatch.setattr(speed, "_CACHE", {})
    monkeypatch.setattr(speed, "probe", lambda: pytest.fail("probed although the store has a probe"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(toy.root / "home-cache"))
    machine = toy.store / "machine" / f"probe-{speed.machine_digest()}.json"
    machine.parent.mkdir(parents=True)
    machine.write_text(json.dumps({"rates": {**REF, "matmul": 50.0}, "cores": 2, "host": "h", "measured": "m"}))
    from graftbench.engine.plan import Planner

    est = Planner(toy.ws()).estimates(["square"], [], set())
    assert est == {"square[x=1]": 3.0, "square[x=2]": 5.0, "square[x=3]": 7.0}  # 1 s + x * 100 GFLOP at 50 GFLOP/s
    out = io.StringIO()
    p = Progress(est, workers=2, out=out, clock=Clock())
    p.started(["square[x=1]"])
    p.finished("square[x=1]")
    first = out.getvalue().splitlines()[0]
    assert "fp32 matmul 50 GFLOP/s" in first and "fitted at 90 GFLOP/s" in first


def test_the_probe_times_its_repetitions_by_the_threads_cpu_clock():
    """A quota's throttled periods and preemptions stop the thread; the probe must not read them as
    a slower machine. Here the repetitions sleep (the thread off the CPU) as long as they work."""

    def loop():
        x = 0
        for i in range(20_000):
            x += i

    def loop_then_wait():
        loop()
        time.sleep(0.005)

    alone = speed._rate(loop, 1.0, 0.05)
    waiting = speed._rate(loop_then_wait, 1.0, 0.05)
    # the loop takes about 2 ms here: timed by the wall, the waiting one would read about a quarter
    # of the other; by the thread's clock it reads 0.6-0.8 of it (waking costs some CPU time)
    assert waiting > 0.45 * alone


def test_once_per_process_work_is_paid_by_the_first_node_holding_it_on_each_worker():
    """A checkpoint's sha256, memoised by the process that computed it, is charged to the first node
    holding its key on each worker: with one worker `b[1]` pays it and `b[2]` does not (the
    rehearsal's second backbone node took 0.0 s where half the hash had been guessed); with two
    side by side, each hashes."""
    clock = Clock()
    once = {"b[1]": {"sha256 x": 12.0}, "b[2]": {"sha256 x": 12.0}}
    p = Progress({"b[1]": 1.0, "b[2]": 1.0}, workers=1, out=Discard(), clock=clock, basis="", cores=1, once=once)
    p.follow({"b[1]": [], "b[2]": ["b[1]"]})
    assert p.left_s() == pytest.approx(12.0 + 2 * (1.0 + IN_PROCESS_OVERHEAD_S))
    p.started(["b[1]"])
    assert p.first["b[1]"] == 13.0 and p.paid == {"sha256 x": 1}
    clock.now = 13.0
    p.finished("b[1]")
    assert p.measured["b[1]"] == pytest.approx(13.0)  # its estimate held the hash: the machine is as guessed
    assert p.ratios()[0] == pytest.approx(1.0)
    assert p.left_s() == pytest.approx(1.0 + IN_PROCESS_OVERHEAD_S)  # b[2] finds the digest memoised
    assert p.share_done() == pytest.approx(13.0 / 14.0)
    two = Progress({"b[1]": 1.0, "b[2]": 1.0}, workers=2, out=Discard(), clock=Clock(), basis="", cores=2, once=once)
    assert two.left_s() == pytest.approx(13.0 + NODE_OVERHEAD_S)
    assert two.share_done() == 0.0
