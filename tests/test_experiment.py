"""The paper's panels as experiments: configs, content-addressed cells, a tiny panel end to
end with a kill in the middle, the dry-run plan and the report."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from graspsrl.errors import ConfigError
from graspsrl.experiment import Plan, cell_states, load_experiment, plan_table, read_costs
from graspsrl.experiment.run import ensure_data
from tests.worlds import LIGHT_OBJECTS, LIGHT_SECTION

PANELS = ("fig_a", "fig_b", "fig_c", "fig_d", "fig_e", "fig_f", "baselines")


@pytest.fixture(scope="module")
def panels(tmp_path_factory) -> dict[str, Path]:
    """fig_c and fig_f as spec files: each panel's own file, its tiny scale's dataset (so
    every stage's world) in the light world (:mod:`tests.worlds`): what the end-to-end runs
    check (stages, kills, resumes, artifacts, reports) does not depend on how full the bin is."""
    import yaml

    from graspsrl.experiment.spec import experiments_dir

    out = tmp_path_factory.mktemp("panels")
    specs = {}
    for name in ("fig_c", "fig_f"):
        raw = yaml.safe_load((experiments_dir() / f"{name}.yaml").read_text())
        tiny = raw["scales"]["tiny"]
        tiny["dataset"] = {**tiny.get("dataset", {}), "world": dict(LIGHT_SECTION)}
        specs[name] = out / f"{name}.yaml"
        specs[name].write_text(yaml.safe_dump(raw, sort_keys=False))
    return specs


@pytest.fixture(scope="module")
def tiny_panel_data(tmp_path_factory, panels) -> Path:
    """The tiny panels' shared dataset (every panel names the same one at tiny scale),
    collected and materialized once through the experiment's own ``ensure_data``."""
    root = tmp_path_factory.mktemp("panel-data")
    plan = Plan(load_experiment(panels["fig_c"]), "tiny", root)
    assert plan.data_dir() == Plan(load_experiment(panels["fig_f"]), "tiny", root).data_dir()
    assert plan.collect_config().world.num_objects == LIGHT_OBJECTS
    ensure_data(plan, ["L0", "L1", "L2", "L3"], 2, "process", lambda line: None)
    return root / "data"


def _with_data(root: Path, data: Path) -> Path:
    """An experiment root that starts with the shared dataset (a copy: runs write cards)."""
    shutil.copytree(data, root / "data")
    return root


def test_every_panel_loads_with_the_papers_cells():
    cells = {name: [c.id for c in load_experiment(name).cells()] for name in PANELS}
    assert len(cells["fig_c"]) == 8  # FM+AE × L0–L3 × 2 seeds
    assert {c.split("/")[1] for c in cells["fig_a"]} == {"L0", "L1", "L2", "L3"}
    assert {c.split("/")[0] for c in cells["fig_d"]} == {"ae", "beta_vae_0.1", "vae", "beta_vae_2"}
    assert {c.split("/")[2] for c in cells["fig_e"]} == {"d4pg", "ddpg"}
    assert {c.split("/")[3] for c in cells["fig_f"]} == {"frozen", "interleaved", "pure"}
    assert load_experiment("fig_c").paper == {"fm_ae/L3/d4pg/frozen": 0.719}  # the text's 71.9 %
    fig_d = {m.label: m for m in load_experiment("fig_d").models}
    assert fig_d["beta_vae_2"].srl == {"beta": 2.0} and fig_d["beta_vae_0.1"].srl == {"beta": 0.1}


def test_artifacts_are_keyed_by_resolved_config(tmp_path):
    exp = load_experiment("fig_c")
    plan = Plan(exp, "tiny", tmp_path)
    l0, l3 = exp.cells(["fm_ae/L0/d4pg/frozen/s0", "fm_ae/L3/d4pg/frozen/s0"])
    a, b = plan.configs(l0), plan.configs(l3)
    assert a.data_dir == b.data_dir  # one dataset for every cell
    assert a.srl_dir != b.srl_dir and a.rl_dir != b.rl_dir
    assert plan.configs(l3) == b  # deterministic
    other = Plan(exp, "cpu", tmp_path).configs(l3)
    assert other.srl_dir != b.srl_dir and other.data_dir != b.data_dir
    assert other.srl.steps == 3000 and other.rl.bc_weight == 1.0 and other.eval_episodes == 300
    fig_f = load_experiment("fig_f")
    frozen, pure = fig_f.cells(["fm_ae/L3/d4pg/frozen/s0", "fm_ae/L3/d4pg/pure/s0"])
    fp = Plan(fig_f, "tiny", tmp_path)
    assert fp.configs(frozen).srl_dir == b.srl_dir  # the same SRL run across panels
    assert fp.configs(pure).rl_dir != fp.configs(frozen).rl_dir


def test_bad_names_are_one_line_errors(tmp_path):
    with pytest.raises(ConfigError, match="no experiment 'fig_z'"):
        load_experiment("fig_z")
    with pytest.raises(ConfigError, match="has no cell"):
        load_experiment("fig_c").cells(["fm_ae/L9/d4pg/frozen/s0"])
    bad = tmp_path / "bad.yaml"
    bad.write_text("models: [nope]\n")
    with pytest.raises(ConfigError, match="unknown model 'nope'"):
        load_experiment(bad)
    r = subprocess.run([sys.executable, "-m", "graspsrl", "experiment", "run", "fig_z"],
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("error: no experiment")


def test_dry_run_plans_every_panel_at_paper_scale(tmp_path):
    for name in PANELS:
        plan = plan_table(name, scale="paper", root=tmp_path)
        assert all(r["state"] == "pending" and r["cpu_h"] > 0 for r in plan["cells"])
        assert plan["total_cpu_h"] > 0
    c = plan_table("fig_c", scale="paper", root=tmp_path)
    row = c["cells"][0]
    # 300k updates at 0.25 per transition = 1.2M robot steps at the measured step cost
    # (experiments/costs.json) plus the eval share
    step_s = read_costs()["env_step_s"]["paper"]["value"]
    assert row["robots_cpu_h"] == pytest.approx(1.2e6 * step_s * 1.22 / 3600, rel=0.01)
    assert "assumed" in json.dumps(c["assumptions"]).lower()


def test_dry_run_reads_the_costs_file_and_names_each_unknown_cost_with_its_command(tmp_path):
    """The costs are data (experiments/costs.json): at cpu scale every fig_c cost is measured;
    at paper scale the SRL and learner rates of the paper networks are not, and the plan
    leaves those hours out and says which command measures each. A costs file without the
    env step leaves the robots' hours unknown as well."""
    cpu = plan_table("fig_c", scale="cpu", root=tmp_path)
    assert cpu["complete"] and cpu["unknown"] == [] and cpu["total_gpu_h_assumed"] > 0
    paper = plan_table("fig_c", scale="paper", root=tmp_path)
    assert not paper["complete"]
    unknown = {u["cost"]: u["measure"] for u in paper["unknown"]}
    assert set(unknown) == {"srl_samples_per_s[paper]", "rl_updates_per_s[paper]"}
    assert unknown["rl_updates_per_s[paper]"].startswith("python bench/rl.py --preset paper")
    row = paper["cells"][0]
    assert row["srl_cpu_h"] is None and row["learner_cpu_h"] is None and not row["complete"]
    assert row["cpu_h"] == pytest.approx(row["robots_cpu_h"] + row["eval_cpu_h"], abs=0.02)

    table = read_costs()
    del table["env_step_s"]
    bare = tmp_path / "costs.json"
    bare.write_text(json.dumps({"format": "graspsrl.experiment.costs/1", "costs": table}))
    got = plan_table("fig_c", scale="cpu", root=tmp_path, costs_file=bare)
    assert [u["cost"] for u in got["unknown"]] == ["env_step_s[cpu]"]
    assert got["cells"][0]["robots_cpu_h"] is None and got["dataset"]["collect_cpu_h"] is None
    r = subprocess.run([sys.executable, "-m", "graspsrl", "experiment", "run", "fig_c",
                        "--scale", "paper", "--dry-run", "--root", str(tmp_path)],
                       capture_output=True, text=True,
                       env={**os.environ, "COLUMNS": "200"})  # fmt: skip
    assert r.returncode == 0, r.stderr
    said = r.stdout + r.stderr
    assert "unknown cost rl_updates_per_s[paper]: measure it with `python bench/rl.py" in said


def test_a_bench_writes_its_figure_into_the_costs_file(tmp_path):
    """``record_cost`` (each bench's ``--write-costs``) adds a dated entry the plan reads."""
    from graspsrl.experiment import record_cost

    path = tmp_path / "costs.json"
    path.write_text(json.dumps({"format": "graspsrl.experiment.costs/1", "costs": read_costs()}))
    entry = record_cost("rl_updates_per_s", "paper", 12.5, unit="updates/s",
                        command="python bench/rl.py --preset paper", path=path)  # fmt: skip
    assert entry["value"] == 12.5 and entry["measured"] and "cores" in entry["machine"]
    plan = plan_table("fig_c", scale="paper", root=tmp_path, costs_file=path)
    assert [u["cost"] for u in plan["unknown"]] == ["srl_samples_per_s[paper]"]
    assert plan["cells"][0]["learner_cpu_h"] == pytest.approx(300_000 / 12.5 / 3600, abs=0.01)


def test_dry_run_prices_conv_training_variants_by_their_measured_update_cost(tmp_path):
    """interleaved and pure train the conv every update: their learner hours come from the
    measured seconds per update at the cell's batch (pixel_update_s), not the latent
    learner's rate; a batch not measured scales linearly from the nearest one."""
    from graspsrl.experiment.costs import Costs

    pixel = read_costs()["pixel_update_s"]
    plan = plan_table("fig_f", scale="cpu", root=tmp_path)
    rows = {r["cell"]: r for r in plan["cells"]}
    frozen, pure = rows["fm_ae/L3/d4pg/frozen/s0"], rows["fm_ae/L3/d4pg/pure/s0"]
    inter = rows["fm_ae/L3/d4pg/interleaved/s0"]
    steps = 16000  # fig_f's cpu scale, batch 256 (the cpu RL preset)
    assert pure["learner_cpu_h"] == pytest.approx(
        steps * pixel["pure/tiny/256"]["value"] / 3600, rel=0.01
    )
    assert inter["learner_cpu_h"] > pure["learner_cpu_h"] > 100 * frozen["learner_cpu_h"]
    costs = Costs(read_costs())
    at32 = pixel["pure/tiny/32"]["value"]
    assert costs.pixel_update_s("pure", "tiny", 128)[0] == pytest.approx(at32 * 4, rel=1e-6)
    assert costs.pixel_update_s("pure", "cpu", 32)[0] is None
    assert [u["cost"] for u in costs.unknown] == ["pixel_update_s[pure/cpu/32]"]


def test_tiny_panel_end_to_end_survives_a_kill_and_reports(tmp_path, panels, tiny_panel_data):
    """A cell killed in its RL stage (its SRL stage done) resumes on the rerun: the finished
    SRL stage is not redone, the cell ends done, and the report tells it from the cells
    never started. One cell: a kill between two cells is the same stage-level resume."""
    root = _with_data(tmp_path / "exp", tiny_panel_data)
    cells = "fm_ae/L3/d4pg/frozen/s0"
    args = [sys.executable, "-m", "graspsrl", "experiment", "run", str(panels["fig_c"]),
            "--scale", "tiny", "--cells", cells, "--root", str(root)]  # fmt: skip
    exp = load_experiment(panels["fig_c"])
    plan = Plan(exp, "tiny", root)
    first = plan.configs(exp.cells([cells])[0])
    done = ".graspsrl-done.json"
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)  # fmt: skip
    deadline = time.time() + 400
    started = first.rl_dir / "config.json"
    while time.time() < deadline and not started.is_file() and proc.poll() is None:
        time.sleep(0.2)
    assert (first.srl_dir / done).is_file() and started.is_file(), "the RL stage did not start"
    killed = proc.poll() is None
    if killed:
        os.killpg(proc.pid, signal.SIGKILL)  # in the RL stage (or its evaluation)
    proc.wait(timeout=60)
    assert killed, "the cell finished before the kill"
    assert not first.eval_file.is_file()
    stamp = (first.srl_dir / done).stat().st_mtime_ns
    r = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert (first.srl_dir / done).stat().st_mtime_ns == stamp, "the SRL stage was redone"
    assert first.eval_file.is_file()
    states = dict(cell_states(panels["fig_c"], scale="tiny", root=root, cells=[cells]))
    assert states == {"fm_ae/L3/d4pg/frozen/s0": "done"}
    marker = json.loads((first.rl_dir / done).read_text())
    assert marker["config"]["level"] == "L3" and "torch" in marker["versions"]

    png = tmp_path / "fig_c.png"
    r = subprocess.run([sys.executable, "-m", "graspsrl", "experiment", "report",
                        str(panels["fig_c"]), "--scale", "tiny", "--root", str(root),
                        "--out", str(png)],
                       capture_output=True, text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert png.stat().st_size > 10_000
    md = Path(png.with_suffix(".md")).read_text()
    assert "| fm_ae L3 d4pg frozen | 1 |" in md and "71.9%" in md and "scripted" in md
    assert "Not yet evaluated" in md and "`fm_ae/L1/d4pg/frozen/s0` (data)" in md  # data done


def test_ray_backend_trains_a_shared_srl_artifact_once_and_starts_each_cell_on_its_own(
    tmp_path, panels, tiny_panel_data
):
    """fig_f's frozen and pure cells of one seed stand on one SRL artifact: on a local Ray
    it is trained once (one done marker, written before either RL stage), then both cells
    run as parallel tasks and finish. A cell's RL task waits on its own encoder only: the
    random-encoder cell (no SRL stage) starts its RL run while that encoder is training,
    rather than behind every SRL stage of the plan."""
    import yaml

    raw = yaml.safe_load(panels["fig_f"].read_text())
    raw["models"] = ["fm_ae", {"label": "random", "model": "random"}]
    raw["scales"]["tiny"]["srl"] = {"steps": 200}  # long enough to overlap the random cell
    spec = tmp_path / "mixed.yaml"
    spec.write_text(yaml.safe_dump(raw, sort_keys=False))
    root = _with_data(tmp_path / "exp", tiny_panel_data)
    cells = "fm_ae/L3/d4pg/frozen/s0,fm_ae/L3/d4pg/pure/s0,random/L3/d4pg/frozen/s0"
    argv = [sys.executable, "-m", "graspsrl", "experiment", "run", str(spec), "--scale",
            "tiny", "--cells", cells, "--root", str(root), "--backend", "ray"]  # fmt: skip
    r = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    exp = load_experiment(spec)
    plan = Plan(exp, "tiny", root)
    frozen, pure, random = (plan.configs(c) for c in exp.cells(cells.split(",")))
    assert frozen.srl_dir == pure.srl_dir and len(list((root / "srl").iterdir())) == 1
    assert random.srl_dir is None
    srl_done = (frozen.srl_dir / ".graspsrl-done.json").stat().st_mtime_ns
    for c in (frozen, pure):
        assert c.eval_file.is_file()
        assert (c.rl_dir / "config.json").stat().st_mtime_ns > srl_done  # RL after the SRL
    assert (random.rl_dir / "config.json").stat().st_mtime_ns < srl_done  # no barrier
    assert random.eval_file.is_file()
    states = dict(cell_states(spec, scale="tiny", root=root, cells=cells.split(",")))
    assert set(states.values()) == {"done"}


ROUNDS = ("round01", "round02", "round03", "round04", "round05", "round06", "round07",
          "round08", "round09", "round09_seed8", "round09_seed9", "round10", "round11",
          "round12", "round13", "round14", "round15", "round16", "round17", "round18",
          "round18p", "round19", "round19p", "round20", "round21", "round22", "round23",
          "round23p", "round24", "round27", "round27p", "round28", "round29",
          "round30", "round31", "round32", "round32p", "round33", "round34", "round35",
          "round36")  # fmt: skip


def test_every_study_round_is_an_experiment_that_resolves_at_every_scale(tmp_path):
    """The rounds that scripts/learning_round* ran are experiment configs: each loads (every
    cell resolves at every scale), and rounds that reuse another's runs share its artifacts
    by key: round 15's L3 s0 is round 14's run, round 16 evaluates round 15's runs ten trials
    a bin, and round 13 trains round 12's runs on from a copy at 16k updates."""
    from graspsrl.experiment.spec import experiments_dir

    assert {p.stem for p in experiments_dir().glob("round*.yaml")} == set(ROUNDS)
    for name in ROUNDS:
        exp = load_experiment(name)
        assert exp.cells(scale="cpu") and exp.cells(scale="tiny")
        assert plan_table(name, scale="cpu", root=tmp_path)["complete"]

    def configs(name, cell):
        exp = load_experiment(name)
        return Plan(exp, "cpu", tmp_path).configs(exp.cells([cell], "cpu")[0])

    r14, r15, r16 = (configs(n, "fm_aecpu/L3/d4pg/frozen/s0")
                     for n in ("round14", "round15", "round16"))  # fmt: skip
    assert r14.rl_dir == r15.rl_dir == r16.rl_dir and r15.eval_file != r16.eval_file
    assert r16.protocol.bin_trials == 10 and r16.protocol.episodes == 600
    assert r15.collect.world.world_version == "v1" and r15.rl.bc_weight == 10.0
    assert r15.rl.robots == 1 and not r15.rl.batch_norm and r15.srl.network == "cpu"
    r12 = configs("round12", "fm_aecpu/L3/d4pg/frozen/s0")
    r12.rl_dir.mkdir(parents=True)  # round 12's run, done under its own label
    r13 = configs("round13", "fm_aecpu_24k/L3/d4pg/frozen/s0")
    assert r13.base_rl_dir == r12.rl_dir and r13.base_rl.steps == 16000 and r13.rl.steps == 24000
    r5 = configs("round05", "fm_ae/L0/d4pg/frozen/s0")
    assert r5.collect.world.gripper_force == 12.0 and r5.protocol.episodes == 100
    assert configs("round05", "truth/L3/d4pg/frozen/s0").protocol.episodes == 300
    assert configs("round01", "fm_ae/L3/d4pg/frozen/s0").collect.world.world_version == "legacy"
    # round 17: truth-scene online in the v3 world (pinned: v4 is the default), no prefill,
    # nothing to collect
    r17 = configs("round17", "truth-scene/L3/d4pg/frozen/s0")
    assert r17.collect.world.world_version == "v3" and r17.srl_dir is None
    assert r17.rl.bc_source == "scripted" and r17.rl.bc_filter and r17.protocol.episodes == 300
    assert plan_table("round17", scale="cpu", root=tmp_path)["dataset"]["episodes"] == 0
    # round 18: round 17 with the truth-plan state, the rest the same
    r18 = configs("round18", "truth-plan/L3/d4pg/frozen/s0")
    assert r18.rl == r17.rl and r18.protocol == r17.protocol and r18.srl_dir is None
    assert r18.rl_dir != r17.rl_dir
    r18p = configs("round18p", "truth-plan/L3/d4pg/frozen/s0")  # its runs, the paper's protocol
    assert r18p.rl_dir == r18.rl_dir and r18p.eval_file != r18.eval_file
    assert r18p.protocol.bin_trials == 10 and r18p.protocol.episodes == 300
    # round 19 (and 19p): panel (c)'s cpu runs in v3, on 300 bins (and 30 x 10); fig_c itself
    # follows the default world (v4), so its runs are others
    for cell in ("fm_ae/L3/d4pg/frozen/s0", "fm_ae/L0/d4pg/frozen/s1"):
        r19c, r19pc, fig = (configs(n, cell) for n in ("round19", "round19p", "fig_c"))
        assert r19c.rl_dir == r19pc.rl_dir and r19c.collect.world.world_version == "v3"
        assert fig.collect.world.world_version == "v4" and fig.rl_dir != r19c.rl_dir
        assert fig.rl == r19c.rl and fig.srl == r19c.srl
    assert configs("round19p", "fm_ae/L3/d4pg/frozen/s0").protocol.bin_trials == 10
    # round 21: round 17 with two robots in their own processes and twice the updates
    r21 = configs("round21", "truth-scene-2r/L3/d4pg/frozen/s0")
    assert (r21.rl.robots, r21.rl.steps, r17.rl.robots, r17.rl.steps) == (2, 12000, 1, 6000)
    assert r21.rl.updates_per_transition == r17.rl.updates_per_transition == 1.0
    assert r21.rl.scripted_horizon == r17.rl.scripted_horizon and r21.protocol == r17.protocol
    assert load_experiment("round21").rl_backend == "process"
    # round 22: round 21's run trained on to 24k updates from a copy, with snapshots
    r21.rl_dir.mkdir(parents=True)
    r22 = configs("round22", "truth-scene-2r-24k/L3/d4pg/frozen/s0")
    assert r22.base_rl_dir == r21.rl_dir and r22.base_rl.steps == 12000 and r22.rl.steps == 24000
    assert r22.rl.snapshot_every == 4000 and r22.curve_episodes == 100
    assert r22.protocol == r21.protocol
    # round 23: round 21 with the BC term on the script's successful episodes only
    r23 = configs("round23", "truth-scene-sbc/L3/d4pg/frozen/s0")
    assert r23.rl == dataclasses.replace(r21.rl, bc_source="scripted-success", snapshot_every=4000)
    assert r23.protocol == r21.protocol and r23.rl_dir != r21.rl_dir
    r23p = configs("round23p", "truth-scene-sbc/L3/d4pg/frozen/s0")  # its runs, 30 x 10
    assert r23p.rl == r23.rl and r23p.rl_dir == r23.rl_dir and r23p.eval_file != r23.eval_file
    assert (r23p.protocol.bin_trials, r23p.protocol.episodes, r23p.curve_episodes) == (10, 300, 0)
    # round 24: round 23 cloning every successful episode, the actor's own too
    r24 = configs("round24", "truth-scene-sil/L3/d4pg/frozen/s0")
    assert r24.rl == dataclasses.replace(r23.rl, bc_source="success")
    assert r24.protocol == r23.protocol and r24.rl_dir != r23.rl_dir
    # round 27: round 23 unchanged, in the v4 world (the default): other runs, other bins' world
    r27 = configs("round27", "truth-scene-sbc/L3/d4pg/frozen/s0")
    assert r27.rl == r23.rl and r27.protocol == r23.protocol and r27.rl_dir != r23.rl_dir
    assert r27.collect.world.world_version == "v4" and r23.collect.world.world_version == "v3"
    assert r27.collect.world == dataclasses.replace(r23.collect.world, world_version="v4",
                                                    stroke=0.115)  # fmt: skip
    r27p = configs("round27p", "truth-scene-sbc/L3/d4pg/frozen/s0")  # its runs, 30 x 10
    assert r27p.rl == r27.rl and r27p.rl_dir == r27.rl_dir and r27p.eval_file != r27.eval_file
    assert (r27p.protocol.bin_trials, r27p.protocol.episodes) == (10, 300)
    assert r27p.collect.world == r27.collect.world
    # rounds 28-36: one change each on a round before it (33: three towards imitation; 34:
    # the update ratio and the schedules counted in updates), the protocol and world the same
    one_change = [
        ("round28", "truth-scene-sh12k", "round27", {"scripted_horizon": 12000}),  # to the end
        ("round29", "truth-scene-turn", "round27", {"yaw_turn_prob": 0.25}),  # wrist turns
        ("round30", "truth-scene-turnbc", "round29", {"bc_turned": True}),  # turns cloned
        ("round31", "expert-explores-truth-scene", "round27",  # uses the expert, labelled
         {"explore_policy": "expert"}),
        ("round32", "truth-scene-sbc-w10", "round27", {"bc_weight": 10.0}),  # BC weight x10
        ("round33", "expert-half-clone-w10", "round31",  # uses the expert: its ceiling
         {"scripted_end": 0.5, "bc_weight": 10.0, "bc_filter": False}),
        ("round34", "truth-scene-utd4", "round27",  # 4 updates a transition, same data
         {"updates_per_transition": 4.0, "steps": 48000, "scripted_horizon": 12000,
          "snapshot_every": 16000, "checkpoint_every": 2000, "log_every": 1000}),
        ("round35", "truth-scene-utd4-ln", "round34",  # the critic layer-normalised
         {"critic_layer_norm": True}),
        ("round36", "truth-scene-sbc-ln", "round27", {"critic_layer_norm": True}),  # at UTD 1
    ]  # fmt: skip
    rounds = {"round27": r27}
    for name, label, base_name, change in one_change:
        base, cfg = rounds[base_name], configs(name, f"{label}/L3/d4pg/frozen/s0")
        rounds[name] = cfg
        assert cfg.rl == dataclasses.replace(base.rl, **change), name
        assert cfg.protocol == base.protocol and cfg.collect.world == base.collect.world
        assert cfg.rl_dir != base.rl_dir
    r32p = configs("round32p", "truth-scene-sbc-w10/L3/d4pg/frozen/s0")  # its runs, 30 x 10
    assert r32p.rl == rounds["round32"].rl and r32p.rl_dir == rounds["round32"].rl_dir
    assert r32p.protocol == r27p.protocol and r32p.eval_file != rounds["round32"].eval_file


def test_a_models_unknown_key_is_a_one_line_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("models:\n  - {model: fm_ae, rl_steps: 3}\n")
    with pytest.raises(ConfigError, match="unknown key 'rl_steps'"):
        load_experiment(bad)
    bad.write_text("models: [truth]\nscales: {tiny: {rl: {steps: 20}, extends: 30}}\n")
    with pytest.raises(ConfigError, match="extends .30. must be below steps"):
        load_experiment(bad)


ARMS = """\
name: arms
title: arms of a round
levels: [L3]
rl_backend: inline
probe: {episodes: 3, seed: 1, fit: [own, train]}
eval_bin_trials: 2
models:
  - {label: fm_ae, model: fm_ae, train: srl}
  - {label: rand_cc, model: random, srl: {network: tiny, coord_conv: true}, rl: {n_step: 2}}
  - {label: rand_long, model: random, srl: {network: tiny},
     scales: {tiny: {rl: {steps: 30}, extends: 20}}}
scales:
  tiny:
    seeds: [0]
    dataset: {episodes: 8, workers: 2, world: LIGHT_SECTION}
    srl: {steps: 30}
    rl: {steps: 20, warmup: 64}
    eval_episodes: 4
""".replace("LIGHT_SECTION", json.dumps(LIGHT_SECTION))  # the panels' dataset (tiny_panel_data)


def test_a_rounds_capabilities_run_at_tiny_scale(tmp_path, tiny_panel_data):
    """Arms with their own settings, an SRL-only arm probed on a held-out dataset (the probes
    fit on its own split and on the train set), a random coord_conv encoder, a run trained on
    from a copy of a shorter one (extends), inline robots and two trials per bin."""
    root = _with_data(tmp_path / "exp", tiny_panel_data)
    spec = tmp_path / "arms.yaml"
    spec.write_text(ARMS)
    r = subprocess.run([sys.executable, "-m", "graspsrl", "experiment", "run", str(spec),
                        "--scale", "tiny", "--root", str(root)],
                       capture_output=True, text=True, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    exp = load_experiment(spec)
    plan = Plan(exp, "tiny", root)
    srl_only, cc, long = (plan.configs(c) for c in exp.cells(scale="tiny"))
    assert [json.loads(f.read_text())["fit"] for f in srl_only.probe_files] == ["own", "train"]
    assert all("probe_r2_target" in json.loads(f.read_text()) for f in srl_only.probe_files)
    assert not srl_only.rl_dir.exists()
    run = json.loads((cc.rl_dir / "config.json").read_text())
    assert run["encoder"]["coord_conv"] and run["rl"]["n_step"] == 2
    assert run["backend"]["name"] == "inline"
    base = json.loads((long.base_rl_dir / "config.json").read_text())
    longer = json.loads((long.rl_dir / "config.json").read_text())
    assert base["rl"]["steps"] == 20 and longer["rl"]["steps"] == 30
    state = json.loads((long.rl_dir / "checkpoint" / "state.json").read_text())
    assert state["step"] == 30 and state["generation"] == 1  # resumed from the copy
    base_state = json.loads((long.base_rl_dir / "checkpoint" / "state.json").read_text())
    assert base_state["step"] == 20  # the shorter run stays as it was
    for c in (cc, long):
        got = json.loads(c.eval_file.read_text())
        assert got["bin_trials"] == 2 and got["episodes"] == 4
    assert json.loads(plan.baseline_file("expert").read_text())["bin_trials"] == 2
    states = dict(cell_states(spec, scale="tiny", root=root))
    assert set(states.values()) == {"done"}

    png = tmp_path / "arms.png"
    from graspsrl.experiment import report

    res = report(spec, png, scale="tiny", root=root)
    md = Path(res["markdown"]).read_text()
    assert "SRL probes on held-out test-object episodes" in md
    # the curves against the learner's steps and against the runs' wall-clock time
    assert res["time_png"] == str(tmp_path / "arms-time.png") and "arms-time.png" in md
    assert Path(res["time_png"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| fm_ae/L3/d4pg/frozen/s0 | train |" in md


def test_truth_scene_is_a_baseline_model_without_an_srl_stage(tmp_path):
    spec = tmp_path / "scene.yaml"
    spec.write_text("name: scene\nmodels: [truth, truth-scene, truth-plan]\nlevels: [L3]\n")
    exp = load_experiment(spec)
    ids = [c.id for c in exp.cells(scale="tiny")]
    assert "truth-scene/L3/d4pg/frozen/s0" in ids and "truth-plan/L3/d4pg/frozen/s0" in ids
    from graspsrl.experiment.spec import SCENE_MODELS
    from graspsrl.rl.run import SCENE_SOURCES

    assert SCENE_MODELS == SCENE_SOURCES  # the light spec names what rl reads online
    plan = Plan(exp, "tiny", tmp_path)
    cell = exp.cells(["truth-scene/L3/d4pg/frozen/s0"], "tiny")[0]
    assert plan.configs(cell).srl_dir is None and plan.configs(cell).srl is None


def test_only_cells_that_read_the_dataset_make_a_run_collect_it(tmp_path):
    from graspsrl.experiment.spec import needs_data

    def cells(text: str) -> tuple:
        spec = tmp_path / "spec.yaml"
        spec.write_text(text)
        exp = load_experiment(spec)
        return exp, exp.cells(scale="tiny")

    # truth-scene cannot be prefilled, and trains no SRL model: nothing to collect
    assert not needs_data(*cells("name: a\nmodels: [truth-scene]\nlevels: [L3]\n"))
    assert not needs_data(*cells("name: a2\nmodels: [truth-scene, truth-plan]\nlevels: [L3]\n"))
    assert not needs_data(*cells("name: b\nprefill: false\nmodels: [truth, random]\n"))
    # truth (prefilled by default), and any SRL model, read it
    assert needs_data(*cells("name: c\nmodels: [truth-scene, truth]\nlevels: [L3]\n"))
    assert needs_data(*cells("name: d\nprefill: false\nmodels: [fm_ae]\nlevels: [L3]\n"))


def test_report_pairs_each_level_with_the_one_before_it(tmp_path):
    """The report's level steps: L_k − L_(k−1) on the bins both played, each on its own rule,
    with the bins only one side wins; an arm missing a level, or an evaluation without
    per-episode outcomes, gives no step."""
    from graspsrl.experiment.report import _steps_table, level_steps

    seeds = list(range(100, 140))

    def write(name, wins, per_episode=True):
        path = tmp_path / f"{name}.json"
        body = {"episodes": len(seeds), "successes": int(sum(wins))}
        if per_episode:
            body["per_episode"] = {"bin_seed": seeds, "success": wins}
        path.write_text(json.dumps(body))
        return path

    l0 = write("l0", [1] * 20 + [0] * 20)  # 50 %
    l1 = write("l1", [1] * 30 + [0] * 10)  # 75 %: wins bins 20-29 that L0 loses
    l3 = write("l3", [1] * 40, per_episode=False)
    files = {"m L0 d4pg frozen": [l0], "m L1 d4pg frozen": [l1], "m L3 d4pg frozen": [l3]}
    levels_of = {g: ("m d4pg frozen", g.split()[1]) for g in files}
    steps = level_steps(("L0", "L1", "L2", "L3"), files, levels_of)
    assert [(s["higher"], s["lower"]) for s in steps] == [("L1", "L0")]  # no L2: no L3 step
    step = steps[0]
    assert step["bins"] == 40
    assert step["difference"] == pytest.approx(0.25)
    assert (step["discordant"]["only_a"], step["discordant"]["only_b"]) == (10, 0)
    assert step["discordant"]["mcnemar_p"] == pytest.approx(2 * 0.5**10)
    lo, hi = step["difference_ci95"]
    assert 0.0 < lo < 0.25 < hi
    table = _steps_table(steps)
    assert "| m d4pg frozen | L1 − L0 | 40 | 75.0% / 50.0% | +25.0 |" in table
    assert "10 / 0 |" in table


def test_world_calibration_records_pair_as_evaluations(tmp_path):
    """``scripts/world_calibration.py evals`` writes a row's records as evaluation JSONs:
    each episode's bin seed is ``bin_seed(7, bin)``, the bins ``rl eval --seed 7`` plays, and
    ``graspsrl compare`` pairs them (a side with itself: no difference, every bin paired)."""
    from graspsrl.collect.policies import bin_seed

    repo = Path(__file__).resolve().parents[1]
    row, data = "mu1.5-stroke11.5-scale0.9-n55-hull", repo / "docs/data/world_calibration"
    argv = [sys.executable, str(repo / "scripts/world_calibration.py"), "evals", "--stage",
            "confirm", "--rows", row, "--out", str(data), "--to", str(tmp_path)]  # fmt: skip
    r = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    lines = (data / f"confirm/{row}.scripted.jsonl").read_text().splitlines()
    recs = [json.loads(x) for x in lines]
    got = json.loads((tmp_path / f"confirm.{row}.scripted.json").read_text())
    assert got["episodes"] == len(recs) == 300 and got["bin_trials"] == 1
    assert got["successes"] == sum(x["success"] for x in recs)
    by_bin = {x["bin"]: x for x in recs}
    per = got["per_episode"]
    assert per["bin_seed"][:3] == [bin_seed(7, b) for b in range(3)]
    assert per["outcome"][5] == by_bin[5]["outcome"]
    a = str(tmp_path / f"confirm.{row}.scripted.json")
    r = subprocess.run([sys.executable, "-m", "graspsrl", "compare", "--a", a, "--b", a],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["bins"] == 300 and json.loads(r.stdout)["difference"] == 0
