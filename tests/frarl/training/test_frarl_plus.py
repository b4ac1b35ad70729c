"""Issue 12's FRARL+ ingredients: search spaces, replay, pool robustness, log-std schedule."""

import json
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import torch

from frarl.callback import FrarlCallback
from frarl.car_following.report import curve_values
from frarl.car_following.training.config import SEARCH_SPACES
from frarl.car_following.training.envs import search_space
from frarl.counterexamples import CounterexamplePool
from frarl.replay import perturb, replay_set, space_bounds, worst_rows
from frarl.reporting import steps_label
from frarl.training.config import config_from_dict, load_config
from frarl.training.init_model import initial_model_path, load_initial_weights
from frarl.training.schedules import LogStdSchedule, log_std_cap
from mtlfalsify.errors import ConfigError


def test_rich_space_is_40_constant_half_second_segments_over_the_full_ranges():
    f = config_from_dict({}).falsification
    rich = search_space(f, "rich")
    assert rich.initial == {"gap_offset": (0.0, 40.0), "v_lead0": (0.0, 40.0)}
    signal = rich.inputs["a_lead"]
    assert (signal.control_points, signal.interpolation) == (40, "constant")
    _, inputs = rich.decode(np.random.default_rng(0).random((3, rich.dim)))
    a = inputs["a_lead"]
    # 25 Hz samples: every 0.5 s block of 12.5 samples is constant; the 40 blocks differ
    starts = np.searchsorted(rich.times, np.arange(40) * 0.5 - 1e-9)
    for row in a:
        assert len(np.unique(row)) == 40
        assert all(len(set(np.round(seg, 12))) == 1 for seg in np.split(row, starts[1:]))
    train = search_space(f)
    assert train.initial["v_lead0"] == (10.0, 40.0)
    # one pool holds the counterexamples of both: the same decoded names
    assert (set(train.initial), set(train.inputs)) == (set(rich.initial), set(rich.inputs))


def test_unknown_space_is_a_located_config_error(tmp_path):
    with pytest.raises(ConfigError, match="did you mean 'rich'"):
        search_space(config_from_dict({}).falsification, "ricj")
    path = tmp_path / "c.yaml"
    path.write_text("falsification:\n  spaces: [train, richer]\n")
    with pytest.raises(ConfigError, match=r"c.yaml:2: falsification.spaces has 'richer'"):
        load_config(path)


def test_cli_space_names_are_the_configs():
    from frarl.car_following.cli_options import SPACES
    from frarl.car_following.envs.dynamics import STANDSTILL_MODES as MODES
    from frarl.registration import STANDSTILL_MODES

    assert SPACES == SEARCH_SPACES
    assert STANDSTILL_MODES == MODES


def test_shipped_frarl_plus_configs_load():
    for name in ("ba", "acc"):
        cfg = load_config(f"configs/{name}_frarl_plus.yaml")
        assert (cfg.system, cfg.falsification.spaces) == (name, ("train", "rich"))
        hold = load_config(f"configs/{name}_frarl_plus_hold.yaml")
        assert (hold.env.standstill, hold.falsification.certify_rounds) == ("hold", 4)
        assert hold.falsification.spaces == ("train", "rich")
        assert initial_model_path(cfg.__class__(**{**cfg.__dict__, "seed": 3})).parts[-2] == (
            "seed_3"
        )


def test_replay_repeats_the_worst_and_perturbs_within_bounds():
    pool = {"x": np.array([0.0, 1.0, 2.0, 3.0]), "u": np.zeros((4, 60))}
    robustness = np.array([-0.1, -0.5, np.nan, -0.3])
    assert worst_rows(robustness, 2).tolist() == [1, 3]  # NaN last
    bounds = {"x": (0.0, 3.0), "u": (-1.0, 1.0)}
    out = replay_set(
        pool, robustness, bounds, worst=2, perturbations=5, rng=np.random.default_rng(1)
    )
    assert out["x"][:6].tolist() == [0.0, 1.0, 2.0, 3.0, 1.0, 3.0]
    assert out["u"].shape == (11, 60)
    near = out["x"][6:]
    assert np.all((near >= 0.0) & (near <= 3.0))
    assert np.all(np.abs(near - np.resize([1.0, 3.0], 5)) < 1.0)  # 0.15-sigma moves
    blocks = out["u"][6:].reshape(5, -1, 1)  # piecewise constant on 25-sample blocks
    assert np.all(out["u"][6:, :25] == out["u"][6:, :1])
    assert -1.0 <= blocks.min() <= blocks.max() <= 1.0
    same = replay_set(pool, robustness, bounds, rng=np.random.default_rng(1))
    assert same["x"].tolist() == pool["x"].tolist()  # both off: Algorithm 1's pool


def test_perturb_without_finite_bounds_keeps_values():
    out = perturb({"x": np.array([2.0])}, np.array([0]), 3, {}, 0.5, np.random.default_rng(0))
    assert out["x"].tolist() == [2.0, 2.0, 2.0]


def test_space_bounds_are_the_widest_over_spaces():
    f = config_from_dict({}).falsification
    bounds = space_bounds([search_space(f), search_space(f, "rich")])
    assert bounds == {"gap_offset": (0.0, 40.0), "v_lead0": (0.0, 40.0), "a_lead": (-10.0, 3.0)}


def test_pool_keeps_robustness_through_drops_and_files(tmp_path):
    pool = CounterexamplePool(3)
    pool.add({"x": np.array([1.0, 2.0])}, [-0.1, -0.2])
    pool.add({"x": np.array([3.0, 4.0])})
    assert pool.arrays["x"].tolist() == [2.0, 3.0, 4.0]
    np.testing.assert_array_equal(pool.robustness, [-0.2, np.nan, np.nan])
    pool.save(tmp_path / "p.npz")
    back = CounterexamplePool.load(tmp_path / "p.npz", 3)
    assert set(back.arrays) == {"x"}
    np.testing.assert_array_equal(back.robustness, pool.robustness)
    with pytest.raises(ConfigError, match="robustness needs 1 values"):
        pool.add({"x": np.array([5.0])}, [1.0, 2.0])


def test_callback_attacks_its_spaces_in_turn_and_replays():
    f = config_from_dict({}).falsification
    spaces = [search_space(f), search_space(f, "rich")]
    cb = FrarlCallback(
        "specs/frarl/ba.mtl", spaces, spec_name="safety", replay_worst=1, perturbations=2
    )
    assert cb.space is spaces[0]
    assert len(cb.spaces) == 2
    cb.pool.add({"gap_offset": np.array([1.0, 2.0]), "v_lead0": np.array([5.0, 6.0]),
                 "a_lead": np.zeros((2, 500))}, [-0.1, -0.4])  # fmt: skip
    first, again = cb.replayed(), cb.replayed()
    assert first["gap_offset"][:3].tolist() == [1.0, 2.0, 2.0]
    assert first["gap_offset"].shape == (5,)
    np.testing.assert_array_equal(first["a_lead"], again["a_lead"])  # seeded by the round
    with pytest.raises(ConfigError, match="perturbation_scale"):
        FrarlCallback("specs/frarl/ba.mtl", spaces, spec_name="safety", perturbation_scale=2.0)


def test_log_std_cap_falls_linearly_after_the_warmup():
    cfg = config_from_dict(
        {"total_steps": 1000, "warmup_steps": 200, "ppo": {"log_std_final": -2.0}}
    )
    assert log_std_cap(cfg, 100) is None
    assert log_std_cap(cfg, 200) == 0.0
    assert log_std_cap(cfg, 600) == pytest.approx(-1.0)
    assert log_std_cap(cfg, 5000) == pytest.approx(-2.0)
    assert log_std_cap(config_from_dict({}), 10**6) is None  # off by default
    schedule = LogStdSchedule(cfg)
    log_std = torch.nn.Parameter(torch.tensor([0.5, -1.5]))
    recorded = {}
    schedule.model = SimpleNamespace(
        num_timesteps=600,
        policy=SimpleNamespace(log_std=log_std),
        logger=SimpleNamespace(record=recorded.__setitem__),
    )
    schedule._on_rollout_start()
    assert log_std.detach().tolist() == [-1.0, -1.5]
    assert recorded == {"train/log_std_cap": pytest.approx(-1.0)}


def test_init_model_needs_a_file(tmp_path):
    cfg = config_from_dict({"init_model": str(tmp_path / "seed_{seed}" / "model.zip"), "seed": 7})
    assert initial_model_path(cfg) == tmp_path / "seed_7" / "model.zip"
    with pytest.raises(ConfigError, match=r"init_model: .*seed_7/model\.zip is not a file"):
        load_initial_weights(None, cfg)


def test_learning_curve_failure_panel_and_step_ticks():
    import pandas as pd

    curves = pd.DataFrame({"collision_rate": [0.01, 0.0], "reverse_rate": [0.02, 0.0]})
    assert curve_values(curves, "failure_rate").tolist() == pytest.approx([3.0, 0.0])
    assert curve_values(curves[["collision_rate"]], "failure_rate") is None
    assert [steps_label(v) for v in (0, 40_000, 1_200_000)] == ["0", "40k", "1.2M"]


def _fake_run(root, failures, falsified):
    import json

    (root / "evaluation").mkdir(parents=True)
    (root / "model.zip").write_bytes(b"")
    for name in ("test", "random"):
        metrics = {"collision_rate": failures, "reverse_rate": 0.0, "mean_reward": -failures,
                   "mean_safe_distance_violations": 0.0}  # fmt: skip
        (root / "evaluation" / f"{name}.json").write_text(json.dumps(metrics))
    for space in ("train", "rich"):
        (root / f"falsification_{space}").mkdir()
        summary = {"n_falsified": falsified, "min_robustness": -0.1 if falsified else 0.2}
        (root / f"falsification_{space}" / "summary.json").write_text(json.dumps(summary))


def test_study_tables_count_broken_runs_and_test_the_ablation(tmp_path):
    from studies.frarl_plus import ablation_markdown, per_seed, run_folders, targets_markdown

    for seed in range(3):
        _fake_run(tmp_path / "ba_plus" / f"seed_{seed}", 0.0, 0)
        _fake_run(tmp_path / "ba_base" / f"seed_{seed}", 0.01 * (seed + 1), 3)
    frame = per_seed(run_folders(tmp_path))
    assert frame.groupby("label").failure_rate.max().to_dict() == {"base": 0.03, "plus": 0.0}
    text = targets_markdown(frame)
    assert "| BA | plus | reverse | 3 | 0/9 | 0/9 | 0.2 / 0.2 |" in text
    assert "| BA | base | reverse | 3 | 9/9 | 9/9 | -0.1 / -0.1 |" in text
    # 3 vs 3 fully separated: the exact one-sided p is 1 / C(6, 3) = 0.05
    assert "| BA | reverse | failure_rate | 0 | 0.02 | 3 vs 3 | 0.05 |" in ablation_markdown(
        frame, "plus", "base"
    )


def test_both_worlds_gives_a_row_per_standstill_model_from_its_own_files(tmp_path):
    from studies.frarl_plus import per_seed, run_folders, suffix, worlds

    run = tmp_path / "ba_hold" / "seed_0"
    _fake_run(run, 0.0, 0)  # the run's own world: hold (its config), no failures
    (run / "config.yaml").write_text("method: frarl\nenv:\n  standstill: hold\n")
    for name in ("test", "random"):  # the other world's files, as frarl evaluate writes them
        metrics = {"collision_rate": 0.0, "reverse_rate": 0.25, "mean_reward": -0.25,
                   "mean_safe_distance_violations": 0.0}  # fmt: skip
        (run / "evaluation" / f"{name}_reverse.json").write_text(json.dumps(metrics))
    (run / "falsification_train_reverse").mkdir()
    summary = {"n_falsified": 3, "min_robustness": -0.5}
    (run / "falsification_train_reverse" / "summary.json").write_text(json.dumps(summary))
    assert worlds(run, both=True) == ["hold", "reverse"]
    assert (suffix(run, "hold"), suffix(run, "reverse")) == ("", "_reverse")
    frame = per_seed(run_folders(tmp_path), both=True).set_index("standstill")
    assert frame.trained.tolist() == ["hold", "hold"]
    assert frame.failure_rate.to_dict() == {"hold": 0.0, "reverse": 0.25}
    assert frame.falsified_train.to_dict() == {"hold": 0, "reverse": 3}
    assert frame.loc["reverse", "robustness_1000_train"] == -0.5
    assert pd.isna(frame.loc["reverse", "falsified_rich"])  # not measured there
    assert len(per_seed(run_folders(tmp_path))) == 1  # own world only by default


def test_the_ablation_summary_has_a_line_per_cell_with_its_exact_p(tmp_path):
    from studies.frarl_plus import ablation_summary_markdown, per_seed, run_folders

    for seed in range(3):
        _fake_run(tmp_path / "ba_plus" / f"seed_{seed}", 0.0, 0)
        _fake_run(tmp_path / "ba_base" / f"seed_{seed}", 0.01 * (seed + 1), 3)
    text = ablation_summary_markdown(per_seed(run_folders(tmp_path)), "plus", ["base", "none"])
    lines = text.splitlines()
    assert lines[2].startswith("| BA | reverse | plus | 3 | 0 | 0 | 0 |")
    # 3 vs 3 fully separated: p = 1 / C(6, 3) = 0.05 for each quantity
    assert lines[3].startswith(
        "| BA | reverse | base | 3 | 3 (p 0.05) | 3 (p 0.05) | 0.02 (p 0.05) |"
    )
    assert len(lines) == 4  # a label without runs has no line
