"""Truth and random encoders, the dataset prefill, the L0 rule, threads, n-step, paired eval."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from graspsrl.collect import world_config
from graspsrl.datasets import open_dataset
from graspsrl.errors import ConfigError, DatasetError
from graspsrl.rl import Backend, EncoderDesc, Replay, RLConfig, new_run, read_run, rl_config, train
from graspsrl.rl.agent.adder import n_step_transitions
from graspsrl.rl.agent.encoders import (
    TRUTH_DIM,
    TruthObserver,
    encode_frames,
    load_frozen,
    random_encoder,
    truth_state,
)
from graspsrl.rl.agent.prefill import any_object_rewards, check_world, prefill_episodes
from graspsrl.rl.config import learner_threads, success_rule
from graspsrl.rl.run import CHECKPOINT_DIR, CONFIG_FILE, REPLAY_DIR, STATE_FILE
from graspsrl.rl.use.evaluate import bin_seed, evaluate, recording_dir
from tests.worlds import LIGHT_OBJECTS, light_world

WORLD = world_config("tiny")
LIGHT = light_world(WORLD)
"""The light world (:mod:`tests.worlds`) for the runs: what they check is the run, not the
bin. Those that prefill take ``light_dataset``, collected in it."""


def small_config(**changes: object) -> RLConfig:
    base = dataclasses.replace(
        rl_config("tiny"),
        robots=1,
        steps=30,
        warmup=16,
        eval_every_attempts=2,
        eval_trials=1,
        log_every=10,
        checkpoint_every=15,
    )
    return dataclasses.replace(base, **changes)


# -- truth --------------------------------------------------------------------------------


def test_truth_state_by_hand() -> None:
    yaw_t = 0.7  # target yaw about z
    quat = [0.0, 0.0, np.sin(yaw_t / 2), np.cos(yaw_t / 2)]
    gripper = np.array([0.10, -0.05, 0.30, 0.2], np.float32)
    target = np.array([0.13, 0.05, 0.04, *quat], np.float32)
    s = truth_state(gripper, target, 1.0, 1.0)
    delta = yaw_t - 0.2
    expected = [
        0.03, 0.10, -0.26,
        np.sin(2 * delta), np.cos(2 * delta),
        0.10, -0.05, 0.30,
        np.sin(0.2), np.cos(0.2),
        1.0, 1.0,
    ]  # fmt: skip
    assert s.shape == (TRUTH_DIM,) and s.dtype == np.float32
    np.testing.assert_allclose(s, expected, atol=1e-6)
    # batched over frames, as the prefill uses it
    many = truth_state(np.stack([gripper] * 3), np.stack([target] * 3), np.array([1.0, 0, 1]))
    assert many.shape == (3, TRUTH_DIM) and many[1, -2] == 0.0 and many[1, -1] == 0.0


def test_truth_observer_reads_info_never_pixels() -> None:
    info = {
        "gripper_pose": np.array([0.0, 0.0, 0.2, 0.0], np.float32),
        "target_pose": np.array([0.1, 0.0, 0.0, 0, 0, 0, 1], np.float32),
    }
    obs = {"rgb": None, "mask": None, "state": np.array([0.0, 0.17], np.float32)}
    latent, state = TruthObserver()(obs, info)
    assert latent.shape == (TRUTH_DIM,)
    np.testing.assert_allclose(latent[:3], [0.1, 0.0, -0.2], atol=1e-6)
    np.testing.assert_array_equal(state, obs["state"])


# -- random encoder -------------------------------------------------------------------------


def test_random_encoder_is_seeded_frozen_and_reloads(tmp_path: Path) -> None:
    torch.manual_seed(123)
    x = torch.randint(0, 256, (2, 12, 128, 128), dtype=torch.uint8)
    a, b, c = (random_encoder("tiny", "L3", s) for s in (0, 0, 1))
    za, zb, zc = a(x), b(x), c(x)
    assert za.shape == (2, 256)
    assert torch.equal(za, zb) and not torch.allclose(za, zc)
    assert not any(p.requires_grad for p in a.parameters())
    a.train()
    assert not a.training  # batch norm stays on its running statistics
    from safetensors.torch import save_file

    save_file({k: v.contiguous() for k, v in a.state_dict().items()}, str(tmp_path / "w.st"))
    desc = EncoderDesc(kind="random", network="tiny", level="L3", seed=0,
                       weights=str(tmp_path / "w.st"))  # fmt: skip
    loaded = load_frozen(desc)
    assert loaded is not None and torch.equal(loaded(x), za)


def test_random_coord_conv_encoder_reloads_and_is_refused_elsewhere(tmp_path: Path) -> None:
    from graspsrl.rl.loop.run_dir import open_run

    run = new_run(small_config(), "random", world=WORLD, network="tiny", coord_conv=True)
    desc = open_run(run, tmp_path / "r", resume=False).run.encoder  # draws and saves it
    assert desc.coord_conv is True and Path(str(desc.weights)).is_file()
    loaded = load_frozen(desc)
    assert loaded is not None
    assert loaded.encoder.rows.conv0[0].weight.shape == (4, 14, 3, 3)  # C + 2 coordinates
    x = torch.randint(0, 256, (2, 12, 128, 128), dtype=torch.uint8)
    assert torch.equal(loaded(x), random_encoder("tiny", "L3", 0, coord_conv=True)(x))
    plain = new_run(small_config(), "random", world=WORLD, network="tiny").encoder
    assert plain.coord_conv is False and plain.weights is None
    out = tmp_path / "truth"
    with pytest.raises(ConfigError, match="--coord-conv is for --encoder random"):
        train(
            new_run(
                small_config(steps=2),
                "truth",
                world=WORLD,
                coord_conv=True,
                backend=Backend("inline"),
            ),
            out,
        )
    assert not out.exists()


def test_random_baseline_run_trains_and_evaluates(tiny_dataset: str, tmp_path: Path) -> None:
    out = tmp_path / "random"
    train(
        new_run(
            small_config(steps=20), "random", world=LIGHT, network="tiny", backend=Backend("inline")
        ),
        out,
    )
    meta = json.loads((out / CONFIG_FILE).read_text())
    assert meta["encoder"]["kind"] == "random" and meta["encoder"]["network"] == "tiny"
    assert Path(meta["encoder"]["weights"]).is_file()
    result = evaluate(out, episodes=2, record=False)
    assert result.stats.episodes == 2 and result.learner_step == 20
    # a moved run loads its own copy of the weights (config.json named the old place)
    moved = tmp_path / "elsewhere" / "random"
    moved.parent.mkdir()
    out.rename(moved)
    again = evaluate(moved, episodes=2, record=False)
    assert again.stats.successes == result.stats.successes and again.learner_step == 20


# -- prefill --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def truth_prefill_run(light_dataset: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("truth") / "run"
    cfg = small_config(steps=24, warmup=16)
    train(new_run(cfg, "truth", world=LIGHT, prefill=light_dataset, backend=Backend("inline")), out)
    return out


def test_prefill_counts_alignment_reward_and_done(truth_prefill_run: Path, light_dataset: str):
    ds = open_dataset(light_dataset)
    meta = json.loads((truth_prefill_run / CONFIG_FILE).read_text())
    record = meta["prefill"]
    total = sum(e.length for e in ds.episodes)
    assert record["dataset_id"] == ds.id and record["episodes"] == len(ds.episodes)
    assert record["transitions"] == total
    assert record["successes"] == sum(e.success for e in ds.episodes)
    # The prefill is in the first checkpoint, row for row (robots append after it).
    desc = read_run(truth_prefill_run).encoder
    episodes = list(prefill_episodes(ds, desc, "L3", LIGHT, any_object=False))
    arrays = Replay.load_any(truth_prefill_run / CHECKPOINT_DIR / REPLAY_DIR).arrays()
    lo = 0
    for ep, pe in zip(ds.episodes, episodes, strict=True):
        n = ep.length
        raw = ds.episode_arrays(ep.index)
        rows = {k: v[lo : lo + n] for k, v in arrays.items()}
        lo += n
        held = (raw["truth/held_id"] >= 0).astype(np.float32)
        z = truth_state(
            raw["truth/gripper_pose"], raw["truth/target_pose"], raw["state"][:, 0], held
        )
        np.testing.assert_allclose(rows["latent"], z[:n], atol=1e-6)
        np.testing.assert_allclose(rows["next_latent"], z[1:], atol=1e-6)
        np.testing.assert_array_equal(rows["next_latent"][:-1], rows["latent"][1:])
        np.testing.assert_array_equal(rows["action"], raw["action"][:n])
        np.testing.assert_array_equal(rows["reward"], raw["reward"][:n])
        assert rows["discount"].tolist() == [1.0] * (n - 1) + [0.0]  # done on the last step
        np.testing.assert_array_equal(pe.transitions["reward"], rows["reward"])
    assert lo == total


def test_prefill_counts_toward_warmup_and_as_scripted(truth_prefill_run: Path) -> None:
    lines = (truth_prefill_run / "metrics.jsonl").read_text().splitlines()
    learner = [json.loads(x) for x in lines if json.loads(x)["event"] == "learner"]
    first = learner[0]
    assert first["prefill_transitions"] > 0
    assert first["transitions"] == first["prefill_transitions"] + first["online_transitions"]
    assert first["scripted_fraction"] == 1.0  # prefilled episodes are scripted experience
    for key in ("updates_per_s", "transitions_per_s", "time_split"):
        assert key in first
    assert set(first["time_split"]) == {"update", "handle", "wait", "checkpoint", "other"}
    state = json.loads((truth_prefill_run / CHECKPOINT_DIR / STATE_FILE).read_text())
    assert state["prefill"]["transitions"] == first["prefill_transitions"]


def _untimed_rows(run: Path) -> list[dict]:
    """metrics.jsonl without its wall-clock fields (times, rates per second, shares)."""
    rows = []
    for line in (run / "metrics.jsonl").read_text().splitlines():
        row = json.loads(line)
        timed = [k for k in row if "time" in k or k.endswith("_s") or k.endswith("_share")]
        rows.append({k: v for k, v in row.items() if k not in timed})
    return rows


def test_serial_run_is_reproducible_from_its_seed(
    truth_prefill_run: Path, light_dataset: str, tmp_path: Path
) -> None:
    """The serial backend is deterministic: the same config, seed, prefill and world give
    the same metrics rows and bit-identical learner weights on one machine."""
    from safetensors.torch import load_file

    again = tmp_path / "again"
    cfg = small_config(steps=24, warmup=16)
    run = new_run(cfg, "truth", world=LIGHT, prefill=light_dataset, backend=Backend("inline"))
    train(run, again)
    rows = _untimed_rows(again)
    assert rows == _untimed_rows(truth_prefill_run)
    assert sum(r["event"] == "learner" for r in rows) >= 2
    weights = load_file(str(again / CHECKPOINT_DIR / "learner.safetensors"))
    first = load_file(str(truth_prefill_run / CHECKPOINT_DIR / "learner.safetensors"))
    assert weights.keys() == first.keys() and len(weights) > 0
    for key, value in weights.items():
        assert torch.equal(value, first[key]), key


def test_truth_run_evaluates_paired_with_both_success_rules(truth_prefill_run: Path) -> None:
    actor = evaluate(truth_prefill_run, episodes=2, seed=3)
    clean = evaluate(truth_prefill_run, episodes=2, seed=3, policy="scripted-clean")
    seeds_actor = open_dataset(truth_prefill_run / "episodes")
    assert [e.seed for e in seeds_actor.episodes] == [bin_seed(3, k) for k in range(2)]
    j = actor.to_json()
    for key in ("target_success_rate", "any_success_rate", "termination_rate", "close_rate"):
        assert 0.0 <= j[key] <= 1.0
    assert clean.any_successes >= clean.target_successes
    # each episode's bin and outcomes, kept in the JSON (what `compare` pairs without frames)
    per = j["per_episode"]
    assert per["bin_seed"] == [bin_seed(3, k) for k in range(2)]
    assert sum(per["target"]) == actor.target_successes and sum(per["any"]) == actor.any_successes
    assert sum(per["success"]) == actor.stats.successes
    assert [int(e.success) for e in seeds_actor.episodes] == per["success"]


def test_paper_protocol_plays_its_trials_in_one_persisting_bin(truth_prefill_run: Path) -> None:
    """``bin_trials=K``: K trials per seeded bin (the paper's 10 on 20 test objects); the bin
    persists between them, and every policy meets the same bins at their first trial."""

    run, k = truth_prefill_run, 3
    bins = evaluate(run, episodes=2 * k, seed=4, policy="scripted-clean", bin_trials=k)
    fresh = evaluate(run, episodes=2, seed=4, policy="scripted-clean")
    evaluate(run, episodes=2 * k, seed=4, bin_trials=k)  # the actor, on the same bins
    rec = open_dataset(recording_dir(run, "scripted-clean", k))
    assert rec.url.endswith("episodes-scripted-clean-bins3") and rec.config["bin_trials"] == k
    assert bins.to_json()["bin_trials"] == k and fresh.to_json()["bin_trials"] == 1
    assert bins.to_json()["per_episode"]["bin_seed"] == [bin_seed(4, b) for b in (0, 0, 0, 1, 1, 1)]
    eps = rec.episodes
    # trial 0 of bin b is seeded like fresh episode b; the later trials play on, unseeded
    assert [e.seed for e in eps] == [bin_seed(4, 0), 0, 0, bin_seed(4, 1), 0, 0]
    plain = open_dataset(recording_dir(run, "scripted-clean"))
    actors = open_dataset(recording_dir(run, "actor", k))
    for b in range(2):
        first = rec.frame(eps[b * k].start)["rgb"]
        np.testing.assert_array_equal(first, plain.frame(plain.episodes[b].start)["rgb"])
        np.testing.assert_array_equal(first, actors.frame(actors.episodes[b * k].start)["rgb"])
        assert eps[b * k].objects == plain.episodes[b].objects
    # The pile persists: a trial's objects are its predecessor's, less the one it lifted out
    # (and any that left the bin), unless a collision refilled the bin (a respawn beyond the
    # seeded one of each bin).
    persisted = 0
    for b in range(2):
        for t in range(1, k):
            before, after = eps[b * k + t - 1], eps[b * k + t]
            lifted = int(before.success)
            if set(after.objects) <= set(before.objects):
                assert len(before.objects) - len(after.objects) >= lifted
                persisted += 1
    assert persisted + (bins.stats.respawns - 2) == 2 * (k - 1)
    assert persisted >= 1
    # compare reads the bins as its units: the fraction of each bin's trials won
    from graspsrl.rl.use import compare as pc
    from graspsrl.rl.use.behaviour import behaviour

    seeds, wins, kk = pc.successes(rec.url)
    assert kk == k and seeds.tolist() == [bin_seed(4, 0), bin_seed(4, 1)]
    expected = [np.mean([e.success for e in eps[b * k : (b + 1) * k]]) for b in range(2)]
    np.testing.assert_allclose(wins, expected)
    with pytest.raises(ConfigError, match="bin_trials"):  # one protocol per comparison
        pc.per_run([rec.url, plain.url])
    # rl behaviour: success by trial index, and how far each close moves in the bin
    out = behaviour(rec.url)
    by_trial = [np.mean([eps[b * k + t].success for b in range(2)]) for t in range(k)]
    np.testing.assert_allclose(out["success_by_trial"], by_trial, atol=1e-3)
    assert out["bin_trials"] == k and "success_by_trial" not in behaviour(plain.url)
    with pytest.raises(ConfigError, match="multiple of bin_trials"):
        evaluate(run, episodes=4, seed=4, policy="scripted", bin_trials=k)


def test_rl_eval_bin_trials_refuses_in_one_line(truth_prefill_run: Path, capsys) -> None:
    from graspsrl.cli.main import main

    for extra, message in (
        (["--episodes", "15", "--bin-trials", "10"], "must be a multiple of --bin-trials"),
        (["--bin-trials", "0"], "--bin-trials must be >= 1"),
        (["--episodes", "10", "--bin-trials", "10", "--persistent"], "needs paired bins"),
    ):
        with pytest.raises(SystemExit) as err:
            main(["rl", "eval", str(truth_prefill_run), *extra])
        assert err.value.code == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and message in lines[0]


def test_diagnose_reads_the_segmented_replay_and_groups_by_outcome(truth_prefill_run: Path):
    """``rl diagnose``: Q per replay group, from the incremental checkpoint's segments."""
    from graspsrl.rl.use.diagnose import critic_diagnostics

    out = critic_diagnostics(truth_prefill_run)
    arrays = Replay.load_any(truth_prefill_run / CHECKPOINT_DIR / REPLAY_DIR).arrays()
    size = out["replay_size"]
    reward, discount = arrays["reward"][:size], arrays["discount"][:size]
    groups = out["groups"]
    assert out["step"] == 24 and size == len(reward)
    assert groups["nonterminal"]["count"] == int((discount > 0).sum())
    assert groups["failed_terminal"]["count"] == int(((discount == 0) & (reward < 0)).sum())
    assert groups.get("success", {}).get("count", 0) == int((reward > 0).sum())
    assert 0.0 <= groups["nonterminal"]["actor_close_rate"] <= 1.0


def test_paired_evaluation_gives_every_policy_the_same_bins(encoder_run: Path, tmp_path: Path):
    out = tmp_path / "run"
    train(
        new_run(
            small_config(steps=16, warmup=16), encoder_run, world=LIGHT, backend=Backend("inline")
        ),
        out,
    )
    firsts = []
    for policy in ("actor", "scripted", "scripted-clean"):
        evaluate(out, episodes=2, seed=11, policy=policy)
        ds = open_dataset(recording_dir(out, policy))
        assert ds.config["policy"] == policy
        assert [e.seed for e in ds.episodes] == [bin_seed(11, 0), bin_seed(11, 1)]
        firsts.append([ds.frame(e.start)["rgb"] for e in ds.episodes])
    for other in firsts[1:]:
        for a, b in zip(firsts[0], other, strict=True):
            np.testing.assert_array_equal(a, b)  # the same bin before the first action
    assert bin_seed(11, 0) != bin_seed(11, 1) != bin_seed(12, 1)
    # the scripts' evaluations left the actor's recording (what export and view read) alone
    assert open_dataset(out / "episodes").config["policy"] == "actor"

    def killed(index: int, success: bool) -> None:
        if index == 1:
            raise KeyboardInterrupt  # a Ctrl-C after the first episode of a second evaluation

    with pytest.raises(KeyboardInterrupt):
        evaluate(out, episodes=3, seed=5, policy="actor", on_episode=killed)
    ds = open_dataset(out / "episodes")  # still the complete recording of seed 11
    assert [e.seed for e in ds.episodes] == [bin_seed(11, 0), bin_seed(11, 1)]
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == []


def test_prefill_refuses_another_world_and_missing_level(tiny_dataset: str) -> None:
    ds = open_dataset(tiny_dataset)
    other = dataclasses.replace(WORLD, num_objects=WORLD.num_objects - 1)
    with pytest.raises(DatasetError, match="num_objects"):
        check_world(ds.config["world"], other, ds.url)
    desc = EncoderDesc(kind="srl", run="x")
    with pytest.raises(DatasetError, match="no level L9|has no level"):
        next(prefill_episodes(ds, desc, "L9", WORLD, any_object=False))


def test_world_file_overrides_the_preset_flat_or_as_a_collect_section(tmp_path: Path) -> None:
    from graspsrl.collect.config import world_from_file

    flat = tmp_path / "world.yaml"
    flat.write_text("gripper_force: 12\nfinger_friction: 0.7\n")
    section = tmp_path / "collect.yaml"
    section.write_text("episodes: 5\nworld:\n  gripper_force: 12.0\n  finger_friction: 0.7\n")
    for path in (flat, section):
        w = world_from_file("tiny", path)
        assert (w.gripper_force, w.finger_friction) == (12.0, 0.7)
        assert (w.width, w.renderer) == (WORLD.width, WORLD.renderer)  # the rest is the preset's
    bad = tmp_path / "bad.yaml"
    bad.write_text("grip: 3\n")
    with pytest.raises(ConfigError, match="unknown config key 'grip'"):
        world_from_file("tiny", bad)


def test_cli_train_takes_its_world_from_a_file_and_refuses_a_prefill_of_another(
    light_dataset: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from graspsrl.cli.main import main

    world = tmp_path / "world.yaml"  # the light world, but for the gripper
    world.write_text(f"gripper_force: 12.0\nnum_objects: {LIGHT_OBJECTS}\n")
    base = ["rl", "train", "--encoder", "truth", "--level", "L3", "--world", str(world)]
    with pytest.raises(SystemExit) as exit_info:  # the dataset's gripper is the preset's 40 N
        main([*base, "--out", str(tmp_path / "refused"), "--prefill", light_dataset])
    assert exit_info.value.code != 0
    err = capsys.readouterr().err
    assert f"gripper_force = {WORLD.gripper_force}" in err and "--world" in err
    assert "Traceback" not in err
    config = tmp_path / "rl.json"
    config.write_text(json.dumps({"warmup": 8, "eval_every_attempts": 50, "log_every": 2}))
    run = tmp_path / "run"
    main([*base, "--out", str(run), "--steps", "2", "--robots", "1", "--backend", "inline",
          "--config", str(config)])  # fmt: skip
    saved = json.loads((run / CONFIG_FILE).read_text())["world"]
    assert saved["gripper_force"] == 12.0 and saved["finger_friction"] == WORLD.finger_friction


def test_prefill_encodes_levels_like_the_robot(tiny_dataset: str, encoder_run: Path) -> None:
    from graspsrl.srl import load_encoder

    ds = open_dataset(tiny_dataset)
    desc = EncoderDesc(kind="srl", run=str(encoder_run))
    ep = next(prefill_episodes(ds, desc, "L3", WORLD, any_object=False))
    first = ds.episodes[0]
    images = ds.episode_arrays(first.index, ["levels/L3"])["levels/L3"]
    enc = load_encoder(encoder_run)
    z = encode_frames(enc, {"levels/L3": images}, "L3", batch_size=3)
    with torch.no_grad():
        single = np.stack([enc(torch.from_numpy(x)[None])[0].numpy() for x in images])
    np.testing.assert_allclose(z, single, rtol=1e-5, atol=1e-5)  # batching changes nothing
    np.testing.assert_allclose(ep.transitions["latent"], z[:-1], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ep.transitions["next_latent"], z[1:], rtol=1e-5, atol=1e-5)


# -- the L0 rule ------------------------------------------------------------------------------


def test_l0_runs_use_any_object_success_unless_overridden() -> None:
    assert success_rule(small_config(level="L0")) is True
    assert success_rule(small_config(level="L3")) is False
    assert success_rule(small_config(level="L0", any_object_success=False)) is False
    assert success_rule(small_config(level="L3", any_object_success=True)) is True


def test_l0_relabel_by_hand() -> None:
    world = world_config("tiny")
    lift = world.lift_height
    arrays = {
        "truth/held_id": np.array([-1, -1, 7, 7], np.int32),
        "state": np.array([[1, 0.2], [1, 0.05], [0, 0.02], [0, lift + 0.01]], np.float32),
        "action": np.array([[0, 0, 0, 0, 1, -1], [0, 0, 0, 0, -1, -1], [0, 0, 0, 0, -1, 1]],
                           np.float32),
    }  # fmt: skip
    reward, success = any_object_rewards(arrays, 3, world)
    assert success
    np.testing.assert_allclose(reward, [-0.05, -0.05, 0.95])
    low = {**arrays, "state": arrays["state"].copy()}
    low["state"][3, 1] = lift - 0.01
    assert any_object_rewards(low, 3, world)[1] is False
    empty = {**arrays, "truth/held_id": np.array([-1, -1, -1, -1], np.int32)}
    assert any_object_rewards(empty, 3, world)[1] is False
    crash = {**arrays, "action": arrays["action"].copy()}
    crash["action"][2, 5] = -1.0  # ended early without the terminate command: a collision
    assert any_object_rewards(crash, 3, world)[1] is False


def test_l0_prefill_relabels_and_target_successes_stay_successes(tiny_dataset: str) -> None:
    ds = open_dataset(tiny_dataset)
    assert "truth/held_id" in ds.frame_arrays
    truth = EncoderDesc(kind="truth", latent_dim=TRUTH_DIM)
    target = list(prefill_episodes(ds, truth, "L0", WORLD, any_object=False))
    anyobj = list(prefill_episodes(ds, truth, "L0", WORLD, any_object=True))
    for t, a in zip(target, anyobj, strict=True):
        assert a.success or not t.success  # a target grasp is also an any-object grasp
        assert float(a.transitions["reward"][-1]) == pytest.approx(0.95 if a.success else -0.05)


def test_l0_rule_is_recorded_in_the_run_config(encoder_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "l0"
    train(
        new_run(small_config(steps=2, level="L0"), "truth", world=LIGHT, backend=Backend("inline")),
        out,
    )
    meta = json.loads((out / CONFIG_FILE).read_text())
    assert meta["rl"]["any_object_success"] is True
    assert meta["world"]["any_object_success"] is True
    with pytest.raises(ConfigError, match="trained on L3"):
        train(new_run(small_config(level="L0"), encoder_run, world=LIGHT), tmp_path / "bad")


# -- threads ------------------------------------------------------------------------------------


def test_learner_threads_leave_one_core_per_robot() -> None:
    assert learner_threads(small_config(robots=2), cores=2) == 1
    assert learner_threads(small_config(robots=1), cores=4) == 3
    assert learner_threads(small_config(robots=8), cores=4) == 1
    assert learner_threads(small_config(robots=2, learner_threads=3), cores=2) == 3
    with pytest.raises(ConfigError):
        small_config(learner_threads=-1)


def test_train_sets_and_restores_the_learner_threads(tmp_path: Path) -> None:
    before = torch.get_num_threads()
    out = tmp_path / "t"
    train(
        new_run(
            small_config(steps=2, learner_threads=1),
            "truth",
            world=LIGHT,
            backend=Backend("inline"),
        ),
        out,
    )
    state = json.loads((out / CHECKPOINT_DIR / STATE_FILE).read_text())
    assert state["learner_threads"] == 1
    assert torch.get_num_threads() == before


# -- n-step ---------------------------------------------------------------------------------------


def test_n_step_targets_by_hand() -> None:
    g = 0.9
    ep = {
        "latent": np.arange(4, dtype=np.float32)[:, None],
        "reward": np.array([-0.05, -0.05, -0.05, 0.95], np.float32),
        "discount": np.array([1, 1, 1, 0], np.float32),
        "next_latent": np.arange(1, 5, dtype=np.float32)[:, None],
    }
    out = n_step_transitions(ep, 3, g)
    r = [
        -0.05 - 0.05 * g - 0.05 * g * g,
        -0.05 - 0.05 * g + 0.95 * g * g,
        -0.05 + 0.95 * g,
        0.95,
    ]
    np.testing.assert_allclose(out["reward"], r, rtol=1e-6)
    # stored discount × γ (the learner's) = γ^m Π d: γ³ for a full window, 0 past the end
    np.testing.assert_allclose(out["discount"] * g, [g**3, 0.0, 0.0, 0.0], rtol=1e-6)
    np.testing.assert_array_equal(out["next_latent"][:, 0], [3, 4, 4, 4])
    np.testing.assert_array_equal(out["latent"], ep["latent"])
    same = n_step_transitions(ep, 1, g)
    for k in ep:
        np.testing.assert_array_equal(same[k], ep[k])


def test_a_run_killed_before_its_first_checkpoint_prefills_on_resume(
    light_dataset: str, tmp_path: Path
) -> None:
    """The run directory exists (config.json written) but no checkpoint does, as after a
    kill during the prefill: resuming with the dataset fills the replay again, the same way
    a new run does, and records it."""
    from graspsrl.rl.loop.run_dir import open_run

    out = tmp_path / "run"
    cfg = small_config(steps=20, warmup=16)
    run = new_run(cfg, "truth", world=LIGHT, prefill=light_dataset, backend=Backend("inline"))
    open_run(run, out, resume=False)  # what train() does first
    assert (out / CONFIG_FILE).is_file() and not (out / CHECKPOINT_DIR).exists()
    train(
        new_run(cfg, "truth", world=LIGHT, prefill=light_dataset, backend=Backend("inline")),
        out,
        resume=True,
    )
    record = json.loads((out / CONFIG_FILE).read_text())["prefill"]
    ds = open_dataset(light_dataset)
    assert record["transitions"] == sum(e.length for e in ds.episodes)
    state = json.loads((out / CHECKPOINT_DIR / STATE_FILE).read_text())
    assert state["prefill"]["transitions"] == record["transitions"]


def test_object_scale_is_part_of_the_world_a_prefill_must_match():
    """A dataset without the field (recorded before it existed) is the as-shipped scale; a
    dataset of smaller objects is another world's, refused in one line naming the field."""
    from graspsrl.config import to_dict

    world = world_config("tiny", version="v1")
    older = to_dict(world)
    del older["object_scale"], older["world_version"]  # a v1 dataset from before either field
    check_world(older, world, "old-dataset", (1, 2))  # accepted: 1.0 is what it was
    with pytest.raises(DatasetError, match=r"object_scale = 0\.8, the run's is 1\.0"):
        check_world(to_dict(dataclasses.replace(world, object_scale=0.8)), world, "ds", (1, 2))


# -- standardised truth ------------------------------------------------------------------


def test_truth_statistics_floor_and_standardize_by_hand() -> None:
    from graspsrl.rl.agent.encoders import STD_FLOOR, standardize, truth_statistics

    x = np.array([[0.0, 1.0, 5.0], [2.0, 1.0, 7.0], [4.0, 1.0, 9.0]])
    stats = truth_statistics(x)
    np.testing.assert_allclose(stats["mean"], [2.0, 1.0, 7.0])
    # population std; the constant column is floored, not divided by zero
    np.testing.assert_allclose(stats["std"], [np.sqrt(8 / 3), STD_FLOOR, np.sqrt(8 / 3)])
    z = standardize(x, EncoderDesc(kind="truth", standardize=stats))
    assert z.dtype == np.float32
    np.testing.assert_allclose(z[:, 0], [-np.sqrt(1.5), 0.0, np.sqrt(1.5)], rtol=1e-6)
    np.testing.assert_array_equal(z[:, 1], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(standardize(x, EncoderDesc(kind="truth")), x.astype(np.float32))
    with pytest.raises(ConfigError, match="N >= 2"):
        truth_statistics(x[:1])


def test_standardized_truth_run_agrees_online_offline_and_in_eval(
    light_dataset: str, tmp_path: Path
) -> None:
    from graspsrl.rl import load_policy
    from graspsrl.rl.agent.encoders import make_observer, standardize

    out = tmp_path / "run"
    cfg = small_config(steps=4, warmup=16, truth_standardize=True)
    train(new_run(cfg, "truth", world=LIGHT, prefill=light_dataset, backend=Backend("inline")), out)
    meta = json.loads((out / CONFIG_FILE).read_text())
    stats = meta["encoder"]["standardize"]
    ds = open_dataset(light_dataset)
    names = ["state", "truth/gripper_pose", "truth/target_pose", "truth/held_id"]
    raw = np.concatenate(
        [encode_frames(None, ds.episode_arrays(e.index, names), "L3") for e in ds.episodes]
    )
    assert stats["dataset_id"] == ds.id and stats["frames"] == len(raw)
    np.testing.assert_allclose(stats["mean"], raw.mean(0), atol=1e-6)
    # The prefilled rows are the standardised states: mean 0, std 1 where the data varies.
    arrays = Replay.load_any(out / CHECKPOINT_DIR / REPLAY_DIR).arrays()
    first = ds.episodes[0]
    desc = read_run(out).encoder
    z = standardize(encode_frames(None, ds.episode_arrays(first.index, names), "L3"), desc)
    np.testing.assert_allclose(arrays["latent"][: first.length], z[:-1], atol=1e-5)
    # Online, the robot's observer applies the same statistics.
    gripper = np.array([0.1, -0.05, 0.2, 0.3])
    target = np.array([0.12, -0.02, 0.03, 0.0, 0.0, 0.0, 1.0])
    info = {"gripper_pose": gripper, "target_pose": target, "held_id": -1}
    obs = {"state": np.array([1.0, 0.2], np.float32)}
    online, _ = make_observer(desc, "L3")(obs, info)
    expect = (truth_state(gripper, target, 1.0, 0.0) - np.array(stats["mean"])) / np.array(
        stats["std"]
    )
    np.testing.assert_allclose(online, expect, rtol=1e-5, atol=1e-5)
    # load_policy standardises a wrapped {"truth", "state"} observation the same way.
    policy = load_policy(out)
    wrapped = {"truth": truth_state(gripper, target, 1.0, 0.0), "state": obs["state"]}
    np.testing.assert_allclose(policy.latent(wrapped, None), online, rtol=1e-6)
    np.testing.assert_array_equal(policy.act(wrapped), policy.act(obs, info))


def test_truth_standardize_needs_truth_and_a_prefill(tiny_dataset: str, tmp_path: Path) -> None:
    cfg = small_config(steps=2, truth_standardize=True)
    with pytest.raises(ConfigError, match="needs --prefill"):
        train(new_run(cfg, "truth", world=WORLD, backend=Backend("inline")), tmp_path / "a")
    with pytest.raises(ConfigError, match="for --encoder truth"):
        train(
            new_run(cfg, "random", world=WORLD, prefill=tiny_dataset, backend=Backend("inline")),
            tmp_path / "b",
        )
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


# -- bc_source: scripted -------------------------------------------------------------------


def test_the_replay_marks_prefilled_rows_scripted_and_actor_rows_not(
    light_dataset: str, tmp_path: Path
) -> None:
    """With no online scripted episode (scripted_start = end = 0) the marks are exactly the
    prefill's rows, and a run cloning only them trains through to its last step."""
    out = tmp_path / "run"
    cfg = small_config(
        steps=24,
        warmup=16,
        bc_weight=1.0,
        bc_source="scripted",
        scripted_start=0.0,
        scripted_end=0.0,
    )
    train(new_run(cfg, "truth", world=LIGHT, prefill=light_dataset, backend=Backend("inline")), out)
    total = sum(e.length for e in open_dataset(light_dataset).episodes)
    replay = Replay.load_any(out / CHECKPOINT_DIR / REPLAY_DIR)
    assert replay.marks_known and replay.scripted_rows == total < len(replay)
    _, marks = replay.sample_marked(4096)
    assert 0 < float(marks.mean()) < 1
    rows = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    last = [r for r in rows if r["event"] == "learner"][-1]
    assert last["step"] == 24
    assert last["replay_scripted_fraction"] == pytest.approx(total / last["replay_size"], abs=1e-4)


def _random_episode(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """One made-up truth-state episode of ``n`` transitions (the last terminal)."""
    from graspsrl.rl.agent.networks import ACTION_DIM, STATE_DIM

    return {
        "latent": rng.normal(size=(n, TRUTH_DIM)).astype(np.float32),
        "state": rng.random((n, STATE_DIM)).astype(np.float32),
        "action": rng.uniform(-1, 1, (n, ACTION_DIM)).astype(np.float32),
        "reward": np.full(n, -0.05, np.float32),
        "discount": np.r_[np.ones(n - 1), 0.0].astype(np.float32),
        "next_latent": rng.normal(size=(n, TRUTH_DIM)).astype(np.float32),
        "next_state": rng.random((n, STATE_DIM)).astype(np.float32),
    }


def test_online_scripted_episodes_are_marked_and_only_they_are_cloned(tmp_path: Path) -> None:
    """LearnerLoop marks an episode's rows by its ``scripted`` flag; with bc_source scripted
    and no marked row in the replay the actor learns exactly as without the BC term."""
    from graspsrl.rl import make_learner
    from graspsrl.rl.loop.learner_loop import LearnerLoop

    rng = np.random.default_rng(0)

    def episode(n: int) -> dict[str, np.ndarray]:
        return _random_episode(rng, n)

    def loop(
        cfg: RLConfig, name: str, flags: list[bool], wins: list[bool] | None = None
    ) -> LearnerLoop:
        torch.manual_seed(0)
        learner = make_learner(cfg, latent_dim=TRUTH_DIM)
        replay = Replay(64, warmup=0, seed=1, latent_dim=TRUTH_DIM)
        state = {"elapsed_s": 0.0, "latest_eval": [None], "episodes": 0, "attempts": [0]}
        (tmp_path / name).mkdir()
        driver = LearnerLoop(cfg, tmp_path / name, learner, replay, state, None)
        for scripted, won, ep in zip(flags, wins or [False] * len(flags), eps, strict=True):
            msg = {"event": "episode", "worker": 0, "attempt": 1, "success": won}
            driver.handle({**msg, "scripted": scripted, "transitions": ep})
        for _ in range(5):
            driver.update()  # samples (marked where bc_source is scripted) and updates
        driver.close()
        return driver

    eps = [episode(4), episode(3), episode(5)]
    base = dataclasses.replace(small_config(), log_every=1000, checkpoint_every=1000)
    marked = loop(
        dataclasses.replace(base, bc_weight=5.0, bc_source="scripted"), "m", [True, False, True]
    )
    assert marked.replay.scripted_rows == 9
    actor_only = [False, False, False]
    plain = loop(dataclasses.replace(base, bc_weight=0.0), "plain", actor_only)
    cloned_none = loop(
        dataclasses.replace(base, bc_weight=5.0, bc_source="scripted"), "n", actor_only
    )
    cloned_all = loop(dataclasses.replace(base, bc_weight=5.0, bc_source="all"), "a", actor_only)
    w = {k: v for k, v in plain.learner.actor.state_dict().items()}
    for k, v in cloned_none.learner.actor.state_dict().items():
        torch.testing.assert_close(v, w[k])
    assert any(
        not torch.allclose(v, w[k]) for k, v in cloned_all.learner.actor.state_dict().items()
    )
    # scripted-success: scripted episodes that all failed give no row to clone (as plain);
    # one scripted success is cloned; an actor's success never is
    success = dataclasses.replace(base, bc_weight=5.0, bc_source="scripted-success")
    failed = loop(success, "f", [True, False, True], [False, True, False])
    for k, v in failed.learner.actor.state_dict().items():
        torch.testing.assert_close(v, plain.learner.actor.state_dict()[k])
    assert failed.replay.scripted_rows == 9
    won = loop(success, "w", [True, False, True], [True, True, False])
    assert any(not torch.allclose(v, w[k]) for k, v in won.learner.actor.state_dict().items())
    _, marks = won.replay.sample_marked(512, "scripted-success")
    assert 0 < float(marks.mean()) < 1
    # success (self-imitation): the actor's own success is cloned, with no scripted success
    own = dataclasses.replace(base, bc_weight=5.0, bc_source="success")
    mine = loop(own, "s", [True, False, True], [False, True, False])
    assert any(not torch.allclose(v, w[k]) for k, v in mine.learner.actor.state_dict().items())
    _, marks = mine.replay.sample_marked(512, "success")
    assert 0 < float(marks.mean()) < 1


def test_bc_turned_marks_the_turned_episodes_as_exploring_and_counts_them(tmp_path: Path) -> None:
    """``bc_turned``: a turned episode's rows carry the scripted mark (so ``scripted-success``
    clones a turned success), an unturned actor episode's do not, and without the field a
    turned episode stays unmarked; the learner row counts the turned episodes and their
    successes. The field needs ``yaw_turn_prob`` > 0."""
    from graspsrl.rl import make_learner
    from graspsrl.rl.loop.learner_loop import LearnerLoop

    with pytest.raises(ConfigError, match="bc_turned needs yaw_turn_prob"):
        small_config(bc_turned=True)
    rng = np.random.default_rng(0)

    def episode(n: int) -> dict[str, np.ndarray]:
        return _random_episode(rng, n)

    # (scripted, turned, success, rows): a script's failure, a turned success, an actor's
    # success, a turned failure
    plays = [(True, False, False, 4), (False, True, True, 3), (False, False, True, 5),
             (False, True, False, 2)]  # fmt: skip
    eps = [episode(n) for *_, n in plays]
    for flag in (True, False):
        cfg = small_config(bc_weight=1.0, bc_source="scripted-success", yaw_turn_prob=0.5,
                           bc_turned=flag, log_every=1, checkpoint_every=1000)  # fmt: skip
        learner = make_learner(cfg, latent_dim=TRUTH_DIM)
        replay = Replay(64, warmup=0, seed=1, latent_dim=TRUTH_DIM)
        state = {"elapsed_s": 0.0, "latest_eval": [None], "episodes": 0, "attempts": [0]}
        (tmp_path / str(flag)).mkdir()
        driver = LearnerLoop(cfg, tmp_path / str(flag), learner, replay, state, None)
        for (scripted, turned, won, _), ep in zip(plays, eps, strict=True):
            msg = {"event": "episode", "worker": 0, "attempt": 1, "success": won}
            driver.handle({**msg, "scripted": scripted, "turned": turned, "transitions": ep})
        assert replay.scripted_rows == (4 + 3 + 2 if flag else 4)
        _, marks = replay.sample_marked(512, "scripted-success")
        # only the turned success's 3 rows of 14 are cloned with the field; none without
        assert float(marks.mean()) == (pytest.approx(3 / 14, abs=0.06) if flag else 0.0)
        driver.update()
        driver.close()
        rows = [json.loads(x) for x in (tmp_path / str(flag) / "metrics.jsonl").read_text()
                .splitlines()]  # fmt: skip
        row = [r for r in rows if r["event"] == "learner"][0]
        assert row["scripted_fraction"] == 0.25 and row["turned_fraction"] == 0.5
        assert row["turned_success_rate"] == 0.5


# -- truth-scene ---------------------------------------------------------------------------


def test_truth_scene_run_reads_the_experts_inputs_online_and_in_its_policy(tmp_path: Path) -> None:
    from graspsrl.collect import ClutterGraspEnv
    from graspsrl.rl import load_policy
    from graspsrl.rl.agent.encoders import TRUTH_SCENE_DIM, truth_scene_state

    cfg = small_config(steps=20, warmup=16, eval_trials=0, checkpoint_every=20)
    with pytest.raises(ConfigError, match="truth-scene cannot be prefilled"):
        new_run(cfg, "truth-scene", world=LIGHT, prefill=str(tmp_path / "any"))
    run = new_run(cfg, "truth-scene", world=LIGHT, backend=Backend("inline"))
    assert run.encoder.kind == "truth" and run.encoder.latent_dim == TRUTH_SCENE_DIM == 60
    assert run.world.scene_truth and not LIGHT.scene_truth
    assert not run.world.render_images and LIGHT.render_images  # it reads info only
    out = tmp_path / "run"
    train(run, out)
    spec = read_run(out)
    assert spec.world.scene_truth and spec.encoder.latent_dim == 60
    policy = load_policy(out)
    env = ClutterGraspEnv(config=spec.world)
    try:
        obs, info = env.reset(seed=3)
        assert not obs["rgb"].any() and not obs["mask"].any()  # no camera rendered
        latent, _ = TruthObserver(dim=60)(obs, info)
        held = float(info["held_id"] >= 0)
        base = truth_state(info["gripper_pose"], info["target_pose"], obs["state"][0], held)
        np.testing.assert_array_equal(latent, truth_scene_state(base, info["scene_truth"]))
        np.testing.assert_allclose(latent[12:14], info["scene_truth"][:2] / 0.1, rtol=1e-5)
        np.testing.assert_array_equal(policy.latent(obs, info), latent)
        action = policy.act(obs, info)
        assert action.shape == (6,) and np.all(np.abs(action) <= 1.0)
        del info["scene_truth"]  # a world without it: one line, not a KeyError
        with pytest.raises(ConfigError, match="no scene_truth"):
            policy.act(obs, info)
    finally:
        env.close()


def test_truth_plan_run_adds_the_plan_in_action_units(tmp_path: Path) -> None:
    """``--encoder truth-plan``: the truth-scene state and ``info["scene_plan"]`` (68,), never
    prefilled; the tool's part maps back to where the tool is. (Training and loading a truth
    run's policy is the truth-scene test's: the same observer and code path.)"""
    from graspsrl.collect import ClutterGraspEnv
    from graspsrl.rl.agent.encoders import (
        TRUTH_PLAN_DIM,
        make_observer,
        truth_plan_state,
        truth_scene_state,
    )

    cfg = small_config(steps=20, warmup=16, eval_trials=0, checkpoint_every=20)
    with pytest.raises(ConfigError, match="truth-plan cannot be prefilled"):
        new_run(cfg, "truth-plan", world=LIGHT, prefill=str(tmp_path / "any"))
    run = new_run(cfg, "truth-plan", world=LIGHT, backend=Backend("inline"))
    assert run.encoder.kind == "truth" and run.encoder.latent_dim == TRUTH_PLAN_DIM == 68
    assert run.world.scene_truth and not run.world.render_images
    observe = make_observer(run.encoder, "L3")
    env = ClutterGraspEnv(config=run.world)
    try:
        obs, info = env.reset(seed=3)
        latent, _ = observe(obs, info)
        held = float(info["held_id"] >= 0)
        base = truth_state(info["gripper_pose"], info["target_pose"], obs["state"][0], held)
        scene = truth_scene_state(base, info["scene_truth"])
        np.testing.assert_array_equal(latent, truth_plan_state(scene, info["scene_plan"]))
        np.testing.assert_array_equal(latent[60:], info["scene_plan"])
        pos, _ = env.workspace.to_world(latent[64:68])  # the tool's own action values
        np.testing.assert_allclose(pos, info["gripper_pose"][:3], atol=1e-5)
        del info["scene_plan"]
        with pytest.raises(ConfigError, match="no scene_plan"):
            observe(obs, info)
    finally:
        env.close()


def test_a_recording_of_a_world_without_images_renders_its_frames(tmp_path: Path) -> None:
    """A truth run's world renders no camera; ``rl eval``'s recording of it still holds the
    frames (a viewer shows them), and the episode is the same."""
    from graspsrl.datasets import open_dataset
    from graspsrl.rl.use.evaluate import baseline_acting, play_policy

    blind = dataclasses.replace(LIGHT, render_images=False)
    got = {}
    for name, world, record in (("plain", LIGHT, None), ("blind", blind, tmp_path / "rec")):
        act, observe = baseline_acting("scripted-clean", 0)
        got[name] = play_policy(world, act, observe, episodes=2, seed=7, record_to=record)
    for key in ("target", "any", "terminate", "close"):
        assert got["blind"][key] == got["plain"][key]
    ds = open_dataset(str(tmp_path / "rec"))
    assert ds.frame(ds.episodes[0].start)["rgb"].any()


def test_eval_classes_each_episode_as_the_world_calibration_does(truth_prefill_run: Path) -> None:
    """``rl eval`` keeps each episode's outcome class (success, empty, other, lost, collision)
    and their counts; they are what ``classify`` (the world calibration's rule) gives on the
    steps of the same script played by hand in the same bins of the same world."""
    from graspsrl.collect import ClutterGraspEnv
    from graspsrl.collect import world as world_mod
    from graspsrl.collect.policies import bin_seed as seed_of
    from graspsrl.collect.policies import make_policy
    from graspsrl.collect.rollout import OUTCOMES, classify
    from graspsrl.rl.run import read_run

    got = evaluate(truth_prefill_run, episodes=4, seed=5, policy="scripted-clean", record=False)
    j = got.to_json()
    classes = j["per_episode"]["outcome"]
    assert len(classes) == 4 and set(classes) <= set(OUTCOMES)
    assert j["outcomes"] == {c: classes.count(c) for c in OUTCOMES}
    assert j["outcomes"]["success"] == got.stats.successes
    assert j["outcomes"]["collision"] == got.stats.collisions
    world = dataclasses.replace(read_run(truth_prefill_run).world, split="test")
    env = ClutterGraspEnv(config=world)
    script = make_policy("scripted-clean", None, 5 + 1)  # as rl eval seeds it: once
    by_hand, walls, angles = [], [], []
    try:
        for k in range(4):
            obs, info = env.reset(seed=seed_of(5, k))
            x, y = (float(v) for v in info["target_pose"][:2])
            half = world_mod.BIN_INNER / 2  # the nearest inner wall, from the bin's geometry
            walls.append(round(100 * (half - max(abs(x - 0.48), abs(y - 0.0))), 1))
            normal = np.array([1.0, 0.0]) if abs(x - 0.48) >= abs(y) else np.array([0.0, 1.0])
            steps, done, angle = [], False, None
            while not done:
                action = script.act(obs, info)
                obs, _, terminated, truncated, info = env.step(action)
                if angle is None and action[4] <= 0.5:  # the first close: the wrist's yaw now
                    yaw = float(info["gripper_pose"][3])
                    cos = abs(-np.sin(yaw) * normal[0] + np.cos(yaw) * normal[1])
                    angle = round(float(np.degrees(np.arccos(min(1.0, cos)))), 1)
                steps.append(info)
                done = terminated or truncated
            by_hand.append(classify(steps))
            angles.append(angle)
    finally:
        env.close()
    assert by_hand == classes
    # each episode's walls: the target's start distance to the nearest wall, and the angle of
    # the fingers' opening to that wall's normal at the first close
    assert j["per_episode"]["wall_cm"] == walls
    assert j["per_episode"]["close_angle_deg"] == angles
    assert all(a is None or 0.0 <= a <= 90.0 for a in angles) and any(a is not None for a in angles)


def test_wall_failures_bands_an_evaluations_episodes_by_the_walls(
    truth_prefill_run: Path, tmp_path: Path
) -> None:
    """``scripts/wall_failures.py`` reads an ``rl eval`` recording and its JSON: every episode
    falls in one band of the target's distance to the nearest wall, with its outcome class."""
    import subprocess
    import sys

    from graspsrl.collect.rollout import OUTCOMES
    from graspsrl.rl.use.evaluate import recording_dir

    got = evaluate(truth_prefill_run, episodes=3, seed=6, policy="scripted")
    path = tmp_path / "eval.json"
    path.write_text(json.dumps(got.to_json()))
    script = Path(__file__).resolve().parents[2] / "scripts" / "wall_failures.py"
    rec = recording_dir(truth_prefill_run, "scripted")
    r = subprocess.run([sys.executable, str(script), str(rec), str(path), "--bands", "5"],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    bands = out["bands_cm"]
    assert list(bands) == ["[0, 5)", "[5, inf)"] and out["episodes"] == 3
    assert sum(b["episodes"] for b in bands.values()) == 3
    for c in OUTCOMES:
        assert sum(b[c] for b in bands.values()) == got.outcomes[c]
    assert out["collisions"]["n"] == got.outcomes["collision"]
    path.write_text(json.dumps({"per_episode": {"outcome": ["success"]}}))  # another eval's
    r = subprocess.run([sys.executable, str(script), str(rec), str(path)],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode != 0 and "not the same evaluation" in r.stderr


def test_yaw_turn_explores_the_other_grasp_axis_and_keys_only_when_set(tmp_path: Path) -> None:
    """``yaw_turn_prob``: an actor's training episode turns the wrist a quarter turn from what
    the actor asks, at every step, and stores the turned action (at 1: every episode; at 0:
    none). At its default it leaves a run's experiment key as before the field."""
    from graspsrl.experiment import Plan, load_experiment
    from graspsrl.rl.agent.acting import turn_yaw
    from graspsrl.rl.loop.robots import RLRobot

    assert turn_yaw(np.array([0, 0, 0, 0.5, 1, 0]))[3] == -0.5
    assert turn_yaw(np.array([0, 0, 0, -0.5, 1, 0]))[3] == 0.5
    assert turn_yaw(np.array([0, 0, 0, 0.0, 1, 0]))[3] == -1.0  # +-90 deg: one grasp
    assert turn_yaw(np.array([0, 0, 0, 1.0, 1, 0]))[3] == 0.0
    with pytest.raises(ConfigError, match="yaw_turn_prob must be a probability"):
        small_config(yaw_turn_prob=1.5)
    for prob in (1.0, 0.0):
        cfg = small_config(scripted_start=0.0, scripted_end=0.0, noise_sigma=0.0,
                           yaw_turn_prob=prob)  # fmt: skip
        robot = RLRobot(new_run(cfg, "truth", world=LIGHT, backend=Backend("inline")), 0)
        try:
            ep = robot.run_episode()
            assert not ep.scripted and ep.length >= 1 and ep.turned == bool(prob)
            t = ep.transitions
            for latent, state, stored in zip(t["latent"], t["state"], t["action"], strict=True):
                asked = robot.policy.act(latent, state, noise=False)
                want = turn_yaw(asked) if prob else asked
                np.testing.assert_allclose(stored, np.clip(want, -1, 1), atol=1e-6)
        finally:
            robot.env.close()
    # the field keys a run only when set: round 27's archived runs keep their keys
    exp = load_experiment("round27")
    plan = Plan(exp, "cpu", tmp_path)
    cell = exp.cells(["truth-scene-sbc/L3/d4pg/frozen/s0"], "cpu")[0]
    assert plan.configs(cell).rl_dir.name.endswith("-8ac34d40a693")  # docs/data/experiments


def test_explore_policy_expert_plays_the_experts_actions_and_keys_only_when_set(
    tmp_path: Path,
) -> None:
    """``explore_policy: expert``: a robot's exploring episode is the privileged expert's,
    action for action (the same env seed, the expert seeded as the script would be, with σ
    ``noise_sigma``), and it is an exploring (scripted-marked) episode. A bad value is one
    line; the default leaves a run's experiment key as before the field."""
    from graspsrl.collect import ClutterGraspEnv, ExpertPolicy, ScriptedPolicy
    from graspsrl.experiment import Plan, load_experiment
    from graspsrl.rl.loop.robots import RLRobot

    with pytest.raises(ConfigError, match="explore_policy must be one of scripted, expert"):
        small_config(explore_policy="oracle")
    cfg = small_config(scripted_start=1.0, scripted_end=1.0, noise_sigma=0.05,
                       explore_policy="expert")  # fmt: skip
    robot = RLRobot(new_run(cfg, "truth", world=LIGHT, backend=Backend("inline")), 0)
    twin = ClutterGraspEnv(config=robot.world)
    try:
        assert isinstance(robot.scripted, ExpertPolicy) and robot.scripted.noise_std == 0.05
        ep = robot.run_episode()
        assert ep.scripted and ep.length >= 1
        seed = np.random.SeedSequence(cfg.seed, spawn_key=(0, 0)).spawn(5)[1]
        expert = ExpertPolicy(twin, seed=int(seed.generate_state(1)[0]), noise_std=0.05)
        obs, info = twin.reset(seed=robot._env_seed)
        played = []
        for _ in range(ep.length):
            action = expert.act(obs, info)
            played.append(action)
            obs, _, terminated, truncated, info = twin.step(action)
            if terminated or truncated:
                break
        np.testing.assert_allclose(ep.transitions["action"], np.stack(played), atol=1e-6)
        assert ep.success == bool(info["success"])
    finally:
        robot.env.close()
        twin.close()
    default = RLRobot(new_run(small_config(), "truth", world=LIGHT, backend=Backend("inline")), 0)
    try:
        assert isinstance(default.scripted, ScriptedPolicy)
    finally:
        default.env.close()
    exp = load_experiment("round27")
    cell = exp.cells(["truth-scene-sbc/L3/d4pg/frozen/s0"], "cpu")[0]
    plan = Plan(exp, "cpu", tmp_path)
    assert plan.configs(cell).rl_dir.name.endswith("-8ac34d40a693")  # the default: unkeyed
