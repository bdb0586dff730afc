//! The config loader as `rewsac train` uses it: presets, a partial file, `--set`, explicit CLI
//! values, and the messages a user reads when one of them is wrong.

use std::path::PathBuf;

use rewsac_common::config::{
    Algo, CheckpointConfig, Config, ConfigError, EvalConfig, ImagineConfig, LogConfig, MODEL_BASED,
    ModelConfig, Overrides, PipelineConfig, PipelineMode, Preset, ReplayConfig, ReweightConfig,
    RunConfig, SacConfig, WeightOptimizer, load_resolved, resolve,
};

fn with_sets(sets: &[&str]) -> Overrides {
    Overrides { sets: sets.iter().map(|s| s.to_string()).collect(), ..Overrides::default() }
}

fn smoke_with(sets: &[&str]) -> Config {
    resolve(Preset::Smoke, &with_sets(sets)).unwrap_or_else(|e| panic!("{sets:?}: {e}"))
}

/// A file under the test's target tmp dir, unique per test name and process.
fn temp_file(name: &str, text: &str) -> PathBuf {
    let path = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("config-test-{}-{name}.toml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path
}

fn preset_path(preset: Preset) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../deploy/configs/{preset}.toml"))
}

fn assert_contains(err: &ConfigError, parts: &[&str]) {
    let message = err.to_string();
    for part in parts {
        assert!(message.contains(part), "message {message:?} lacks {part:?}");
    }
}

fn set_error(sets: &[&str]) -> ConfigError {
    match resolve(Preset::Smoke, &with_sets(sets)) {
        Ok(config) => panic!("{sets:?} was accepted: {config:?}"),
        Err(e) => e,
    }
}

fn file_error(name: &str, text: &str) -> (ConfigError, String) {
    let path = temp_file(name, text);
    let overrides = Overrides { file: Some(path.clone()), ..Overrides::default() };
    match resolve(Preset::Smoke, &overrides) {
        Ok(config) => panic!("{text:?} was accepted: {config:?}"),
        Err(e) => (e, path.display().to_string()),
    }
}

/// The shape of a TOML value: keys and types, values left out.
fn shape(value: &toml::Value) -> String {
    match value {
        toml::Value::Table(t) => {
            let fields: Vec<String> = t.iter().map(|(k, v)| format!("{k}: {}", shape(v))).collect();
            format!("{{{}}}", fields.join(", "))
        }
        toml::Value::Array(items) => format!("[{}]", items.first().map(shape).unwrap_or_default()),
        other => other.type_str().to_string(),
    }
}

#[test]
fn every_preset_resolves_validates_and_parses_by_name() {
    for preset in Preset::ALL {
        let config = resolve(preset, &Overrides::default()).unwrap();
        config.validate().unwrap();
        assert_eq!(preset.name().parse::<Preset>().unwrap(), preset);
        // The embedded text is the file in deploy/configs, and it resolves to a full config.
        let text = std::fs::read_to_string(preset_path(preset)).unwrap();
        assert_eq!(text, preset.toml(), "{preset}");
        let written = temp_file(&format!("preset-{preset}"), &config.to_toml().unwrap());
        assert_eq!(load_resolved(&written).unwrap(), config, "{preset}");
    }
    assert_eq!(Preset::default(), Preset::Fast);
}

#[test]
fn every_other_config_file_applies_over_every_preset() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../deploy/configs");
    let presets: Vec<String> = Preset::ALL.iter().map(|p| format!("{p}.toml")).collect();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|entry| entry.unwrap().path())
        .filter(|path| !presets.iter().any(|p| path.ends_with(p)))
        .collect();
    files.sort();
    assert!(files.iter().any(|f| f.ends_with("model-based.toml")), "{files:?}");
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        let partial: toml::Value = toml::from_str(&text).unwrap();
        for preset in Preset::ALL {
            let overrides = Overrides { file: Some(file.clone()), ..Overrides::default() };
            let config = resolve(preset, &overrides)
                .unwrap_or_else(|e| panic!("{} over {preset}: {e}", file.display()));
            config.validate().unwrap();
            // Every key the file sets is the resolved value.
            let resolved = toml::Value::try_from(&config).unwrap();
            for (section, keys) in partial.as_table().unwrap() {
                for (key, value) in keys.as_table().unwrap() {
                    assert_eq!(
                        &resolved[section][key],
                        value,
                        "{}: {section}.{key}",
                        file.display()
                    );
                }
            }
        }
    }
}

#[test]
fn model_based_algorithms_take_the_fast_presets_model_based_defaults() {
    let fast = |algo: Option<Algo>, sets: &[&str]| {
        let overrides = Overrides { algo, ..with_sets(sets) };
        resolve(Preset::Fast, &overrides).unwrap_or_else(|e| panic!("{algo:?} {sets:?}: {e}"))
    };
    let entropy_and_random_steps = |c: &Config| (c.sac.target_entropy_scale, c.sac.random_steps);
    assert_eq!(entropy_and_random_steps(&fast(Some(Algo::Sac), &[])), (1.0, 1000));
    for algo in [Algo::PeSac, Algo::RewPeSac] {
        assert_eq!(entropy_and_random_steps(&fast(Some(algo), &[])), (0.5, 5000), "{algo:?}");
    }
    // The algorithm may come from any layer, the last one that names it deciding.
    assert_eq!(fast(None, &[]).run.algo, Algo::RewPeSac);
    assert_eq!(entropy_and_random_steps(&fast(None, &[])), (0.5, 5000));
    assert_eq!(entropy_and_random_steps(&fast(None, &["run.algo=sac"])), (1.0, 1000));
    let sac_then_pe = fast(None, &["run.algo=sac", "run.algo=pe-sac"]);
    assert_eq!(entropy_and_random_steps(&sac_then_pe), (0.5, 5000));
    assert_eq!(entropy_and_random_steps(&fast(Some(Algo::Sac), &["run.algo=pe-sac"])), (1.0, 1000));
    // A user's value wins over the model-based default.
    let own = fast(Some(Algo::PeSac), &["sac.random_steps=2000"]);
    assert_eq!(entropy_and_random_steps(&own), (0.5, 2000));
    // The grids' `--config deploy/configs/model-based.toml` over `fast` changes nothing for the
    // model-based algorithms, so their runs resolve as they did before the preset took it in,
    // and gives SAC the same start steps and target entropy.
    let model_based =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../deploy/configs/model-based.toml");
    for algo in Algo::ALL {
        let with_file =
            Overrides { algo: Some(algo), file: Some(model_based.clone()), ..Overrides::default() };
        let with_file = resolve(Preset::Fast, &with_file).unwrap();
        assert_eq!(entropy_and_random_steps(&with_file), (0.5, 5000), "{algo:?}");
        if algo.is_model_based() {
            assert_eq!(with_file, fast(Some(algo), &[]), "{algo:?}");
        }
    }
    // The overlay is no section of a run's config.
    assert!(!fast(None, &[]).to_toml().unwrap().contains(MODEL_BASED));
}

#[test]
fn presets_share_one_shape_so_any_of_them_is_the_schema() {
    let without_overlay = |p: &Preset| {
        let mut table: toml::Table = p.toml().parse().unwrap();
        table.remove(MODEL_BASED);
        toml::Value::Table(table)
    };
    let shapes: Vec<String> = Preset::ALL.iter().map(|p| shape(&without_overlay(p))).collect();
    assert_eq!(shapes[0], shapes[1]);
    assert_eq!(shapes[0], shapes[2]);
    // Floats written as floats: `lr = 1` in a preset would make `--set sac.lr=0.5` a type error.
    assert!(shapes[0].contains("lr: float") && shapes[0].contains("gamma: float"), "{}", shapes[0]);
}

#[test]
fn smoke_preset_values_are_what_the_file_says() {
    let expected = Config {
        run: RunConfig {
            algo: Algo::Sac,
            task: "InvertedPendulum-v5".to_string(),
            seed: 1,
            steps: 600,
        },
        sac: SacConfig {
            hidden: vec![32, 32],
            lr: 1e-3,
            batch_size: 32,
            gamma: 0.99,
            tau: 0.005,
            init_alpha: 1.0,
            target_entropy_scale: 1.0,
            random_steps: 100,
            updates_per_step: 1,
            squash_epsilon: 1e-6,
            threads: 1,
        },
        replay: ReplayConfig { capacity: 10000 },
        model: ModelConfig {
            members: 3,
            elites: 2,
            hidden: vec![32, 32],
            lr: 1e-3,
            weight_decay: vec![2.5e-5, 5e-5, 1e-4],
            batch_size: 32,
            holdout_ratio: 0.2,
            max_holdout: 5000,
            patience: 5,
            improvement: 0.01,
            max_epochs: 20,
            bound_penalty: 0.01,
            train_every: 100,
            threads: 1,
        },
        imagine: ImagineConfig {
            samples_per_member: 2,
            horizon: 3,
            rollouts: 4,
            explore_temperature: 10.0,
            retain: 10,
            updates_per_step: 2,
            real_updates_per_step: 1,
        },
        reweight: ReweightConfig {
            learn: true,
            gru_hidden: 16,
            last_bias: 3.0,
            optimizer: WeightOptimizer::Adam,
            lr: 1e-3,
            inner_lr: 1e-3,
            meta_rollouts: 4,
            meta_batch: 32,
            meta_every: 1,
            normalize_weights: false,
            probe_temperatures: vec![1.0, 10.0],
            probe_rollouts: 4,
            probe_every: 50,
        },
        eval: EvalConfig { every: 300, episodes: 2 },
        checkpoint: CheckpointConfig { every: 200 },
        log: LogConfig { train_every: 100 },
        pipeline: PipelineConfig {
            actors: 1,
            steps_per_actor: 1,
            mode: PipelineMode::Sync,
            max_staleness: 0,
            deadline_s: 60.0,
        },
    };
    assert_eq!(resolve(Preset::Smoke, &Overrides::default()).unwrap(), expected);
}

#[test]
fn set_overrides_floats_ints_arrays_and_bare_strings() {
    let c = smoke_with(&[
        "sac.lr=2.5e-4",
        "sac.batch_size = 64",
        "sac.hidden=[64, 64, 16]",
        "run.task=Hopper-v5",
        "run.algo=rew-pe-sac",
        "sac.gamma=1",
        "sac.tau=0.5",
    ]);
    assert_eq!(c.sac.lr, 2.5e-4);
    assert_eq!(c.sac.batch_size, 64);
    assert_eq!(c.sac.hidden, vec![64, 64, 16]);
    assert_eq!(c.run.task, "Hopper-v5");
    assert_eq!(c.run.algo, Algo::RewPeSac);
    assert_eq!(c.sac.gamma, 1.0, "an integer is accepted for a float key");
    assert_eq!(c.sac.tau, 0.5);
    assert_eq!(c.sac.init_alpha, 1.0, "untouched keys keep the preset's value");
    // A quoted TOML string works too, and later --set arguments win.
    let c = smoke_with(&["run.task=\"Walker2d\"", "sac.lr=1e-2", "sac.lr=3e-2"]);
    assert_eq!((c.run.task.as_str(), c.sac.lr), ("Walker2d", 3e-2));
}

#[test]
fn precedence_is_preset_then_file_then_set_then_cli() {
    let file = temp_file(
        "precedence",
        "[sac]\nlr = 0.01\ntau = 0.02\n\n[run]\nseed = 5\ntask = \"Hopper\"\nsteps = 900\n",
    );
    let overrides = Overrides {
        file: Some(file),
        sets: vec!["sac.lr=0.03".to_string(), "run.seed=6".to_string()],
        algo: Some(Algo::PeSac),
        seed: Some(7),
        ..Overrides::default()
    };
    let c = resolve(Preset::Smoke, &overrides).unwrap();
    assert_eq!(c.sac.tau, 0.02, "file over preset");
    assert_eq!(c.run.task, "Hopper", "file over preset");
    assert_eq!(c.run.steps, 900, "file over preset");
    assert_eq!(c.sac.lr, 0.03, "--set over file");
    assert_eq!(c.run.seed, 7, "CLI over --set");
    assert_eq!(c.run.algo, Algo::PeSac, "CLI over preset");
    assert_eq!(c.sac.gamma, 0.99, "a partial [sac] keeps the preset's other keys");
    assert_eq!(c.sac.hidden, vec![32, 32]);

    let cli = Overrides {
        sets: vec!["run.task=Ant".to_string(), "run.steps=50".to_string()],
        task: Some("Swimmer-v5".to_string()),
        steps: Some(70),
        ..Overrides::default()
    };
    let c = resolve(Preset::Smoke, &cli).unwrap();
    assert_eq!((c.run.task.as_str(), c.run.steps), ("Swimmer-v5", 70));
}

#[test]
fn unknown_keys_list_the_keys_of_their_section() {
    let err = set_error(&["sac.lrr=1e-3"]);
    assert!(matches!(&err, ConfigError::UnknownKey { key, .. } if key == "sac.lrr"), "{err:?}");
    assert_contains(&err, &["`sac.lrr`", "--set `sac.lrr=1e-3`", "keys of [sac]:", "lr", "hidden"]);
    assert_contains(&err, &["batch_size", "updates_per_step"]);

    let (err, path) = file_error("unknown-key", "[eval]\nepisodes = 3\nevry = 10\n");
    assert_contains(&err, &["`eval.evry`", &path, "keys of [eval]: episodes, every"]);

    let err = set_error(&["planner.size=3"]);
    assert_contains(&err, &["unknown key `planner`", "sections:", "checkpoint", "replay", "sac"]);

    // A key written outside its section: the message points at where it belongs.
    let (err, path) = file_error("misplaced", "seed = 3\n");
    assert_contains(&err, &["unknown key `seed`", &path, "did you mean `run.seed`"]);
}

#[test]
fn wrong_types_name_the_key_what_was_found_and_what_is_allowed() {
    let err = set_error(&["sac.batch_size=abc"]);
    assert!(matches!(&err, ConfigError::WrongType { key, .. } if key == "sac.batch_size"));
    assert_contains(&err, &["`sac.batch_size` must be an integer", "got a string (\"abc\")"]);
    assert_contains(&err, &["like 32", "--set `sac.batch_size=abc`"]);

    let err = set_error(&["sac.batch_size=1.5"]);
    assert_contains(&err, &["`sac.batch_size` must be an integer", "got a float (1.5)", "no `.`"]);

    let err = set_error(&["sac.lr=fast"]);
    assert_contains(&err, &["`sac.lr` must be a number", "got a string (\"fast\")"]);

    let err = set_error(&["run.task=3"]);
    assert_contains(&err, &["`run.task` must be a string", "got an integer (3)"]);

    let (err, path) = file_error("wrong-type", "[run]\nseed = \"one\"\n");
    assert_contains(&err, &["`run.seed` must be an integer", &path]);
}

#[test]
fn array_elements_are_type_checked() {
    let err = set_error(&["sac.hidden=[64, \"wide\"]"]);
    assert_contains(&err, &["`sac.hidden[1]` must be an integer", "got a string (\"wide\")"]);

    let err = set_error(&["sac.hidden=[64, 6.5]"]);
    assert_contains(&err, &["`sac.hidden[1]` must be an integer", "got a float (6.5)"]);

    let err = set_error(&["sac.hidden=64"]);
    assert_contains(&err, &["`sac.hidden` must be an array of integers", "like [32, 32]"]);
}

#[test]
fn negative_numbers_for_unsigned_keys_say_they_must_be_non_negative() {
    for (set, key) in [
        ("sac.batch_size=-3", "`sac.batch_size`"),
        ("run.seed=-1", "`run.seed`"),
        ("sac.hidden=[64, -8]", "`sac.hidden[1]`"),
    ] {
        let err = set_error(&[set]);
        assert!(matches!(err, ConfigError::WrongType { .. }), "{set}: {err:?}");
        assert_contains(&err, &[key, "≥ 0", "got an integer (-"]);
    }
}

#[test]
fn unknown_algo_lists_the_algorithms() {
    let err = set_error(&["run.algo=ppo"]);
    assert_contains(&err, &["`run.algo` must be one of sac, pe-sac, rew-pe-sac", "\"ppo\""]);
    assert_eq!("pe-sac".parse::<Algo>().unwrap(), Algo::PeSac);
    let err = "PPO".parse::<Algo>().unwrap_err();
    assert_contains(&err, &["`PPO`", "sac, pe-sac, rew-pe-sac"]);
}

#[test]
fn a_section_cannot_be_set_to_a_value() {
    let err = set_error(&["sac=3"]);
    assert_contains(
        &err,
        &["`sac` must be a section (set one of its keys instead:", "lr", "got an integer (3)"],
    );
}

#[test]
fn malformed_set_arguments_show_the_expected_form() {
    for arg in ["sac.lr", "=3", "sac.=3", ".lr=3", "sac..lr=3"] {
        let err = set_error(&[arg]);
        assert!(matches!(err, ConfigError::SetSyntax { .. }), "{arg}: {err:?}");
        assert_contains(&err, &[&format!("`{arg}`"), "key=value", "sac.lr=1e-3"]);
    }
}

#[test]
fn unreadable_and_invalid_files_name_the_path() {
    let missing = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("no-such-config.toml");
    let overrides = Overrides { file: Some(missing.clone()), ..Overrides::default() };
    let err = resolve(Preset::Fast, &overrides).unwrap_err();
    assert!(matches!(err, ConfigError::Read { .. }), "{err:?}");
    assert_contains(&err, &["cannot read config file", &missing.display().to_string()]);

    let (err, path) = file_error("syntax", "[sac]\nlr = = 3\n");
    assert!(matches!(err, ConfigError::Syntax { .. }), "{err:?}");
    assert_contains(&err, &["invalid TOML", &path, "line 2"]);

    let err = load_resolved(&missing).unwrap_err();
    assert_contains(&err, &[&missing.display().to_string()]);
}

#[test]
fn out_of_range_values_name_the_key_the_value_and_the_range() {
    let cases: &[(&str, &str, &str)] = &[
        ("sac.lr=0", "`sac.lr` = 0", "finite and > 0"),
        ("sac.lr=-1e-3", "`sac.lr` = -0.001", "> 0"),
        ("sac.lr=nan", "`sac.lr` = NaN", "finite"),
        ("sac.gamma=0", "`sac.gamma` = 0", "(0, 1]"),
        ("sac.gamma=1.01", "`sac.gamma` = 1.01", "(0, 1]"),
        ("sac.tau=0.0", "`sac.tau` = 0", "(0, 1]"),
        ("sac.tau=2", "`sac.tau` = 2", "(0, 1]"),
        ("sac.init_alpha=0", "`sac.init_alpha` = 0", "> 0"),
        ("sac.init_alpha=inf", "`sac.init_alpha` = inf", "finite"),
        ("sac.target_entropy_scale=-inf", "`sac.target_entropy_scale` = -inf", "finite"),
        ("sac.batch_size=0", "`sac.batch_size` = 0", "> 0"),
        ("sac.updates_per_step=0", "`sac.updates_per_step` = 0", "> 0"),
        ("sac.hidden=[]", "`sac.hidden` = []", "non-empty"),
        ("sac.hidden=[64, 0]", "`sac.hidden[1]` = 0", "> 0"),
        ("replay.capacity=0", "`replay.capacity` = 0", "> 0"),
        ("eval.every=0", "`eval.every` = 0", "> 0"),
        ("eval.episodes=0", "`eval.episodes` = 0", "> 0"),
        ("checkpoint.every=0", "`checkpoint.every` = 0", "> 0"),
        ("log.train_every=0", "`log.train_every` = 0", "> 0"),
        ("run.steps=0", "`run.steps` = 0", "> 0"),
        ("sac.batch_size=20000", "`sac.batch_size` = 20000", "≤ `replay.capacity` (10000)"),
        ("reweight.gru_hidden=0", "`reweight.gru_hidden` = 0", "> 0"),
        ("reweight.last_bias=inf", "`reweight.last_bias` = inf", "finite"),
        ("reweight.lr=nan", "`reweight.lr` = NaN", "finite and ≥ 0"),
        ("reweight.inner_lr=0", "`reweight.inner_lr` = 0", "finite and > 0"),
        ("reweight.meta_rollouts=0", "`reweight.meta_rollouts` = 0", "> 0"),
        ("reweight.meta_batch=0", "`reweight.meta_batch` = 0", "> 0"),
        ("reweight.meta_every=0", "`reweight.meta_every` = 0", "> 0"),
        ("reweight.probe_temperatures=[1.0, -2.0]", "`reweight.probe_temperatures[1]` = -2", "> 0"),
        ("reweight.probe_every=0", "`reweight.probe_every` = 0", "> 0"),
        ("pipeline.actors=0", "`pipeline.actors` = 0", "1 to 64"),
        ("pipeline.actors=65", "`pipeline.actors` = 65", "1 to 64"),
        ("pipeline.steps_per_actor=0", "`pipeline.steps_per_actor` = 0", "> 0"),
        ("pipeline.max_staleness=2", "`pipeline.max_staleness` = 2", "0 in `sync` mode"),
        ("pipeline.deadline_s=0", "`pipeline.deadline_s` = 0", "> 0"),
        ("pipeline.deadline_s=inf", "`pipeline.deadline_s` = inf", "finite"),
    ];
    for &(set, key_and_value, allowed) in cases {
        let err = set_error(&[set]);
        assert!(matches!(err, ConfigError::OutOfRange { .. }), "{set}: {err:?}");
        assert_contains(&err, &[key_and_value, allowed]);
    }
    // The bounds themselves are allowed.
    let c = smoke_with(&["sac.gamma=1", "sac.tau=1", "sac.batch_size=10000", "sac.random_steps=0"]);
    assert_eq!((c.sac.gamma, c.sac.tau, c.sac.batch_size), (1.0, 1.0, 10000));
}

#[test]
fn explicit_cli_values_are_validated_too() {
    let zero_steps = Overrides { steps: Some(0), ..Overrides::default() };
    let err = resolve(Preset::Fast, &zero_steps).unwrap_err();
    assert_contains(&err, &["`run.steps` = 0", "> 0"]);

    // TOML cannot hold it, so RUN_DIR/config.toml could not either.
    let huge_seed = Overrides { seed: Some(u64::MAX), ..Overrides::default() };
    let err = resolve(Preset::Fast, &huge_seed).unwrap_err();
    assert_contains(&err, &["`run.seed` = 18446744073709551615", "9223372036854775807"]);
}

#[test]
fn unknown_tasks_list_the_registered_tasks() {
    let err = set_error(&["run.task=Hopper-v4"]);
    assert!(matches!(err, ConfigError::UnknownTask { .. }), "{err:?}");
    assert_contains(&err, &["`Hopper-v4`", "`run.task`", "HalfCheetah, Walker2d", "Hopper-v5"]);
    assert_contains(&err, &["InvertedPendulum-v5", "SlimHumanoid"]);

    let cli = Overrides { task: Some("cartpole".to_string()), ..Overrides::default() };
    let err = resolve(Preset::Smoke, &cli).unwrap_err();
    assert_contains(&err, &["`cartpole`", "Humanoid-v5"]);
}

#[test]
fn unknown_preset_lists_the_presets() {
    let err = "huge".parse::<Preset>().unwrap_err();
    assert_contains(&err, &["`huge`", "paper, fast, smoke"]);
}

#[test]
fn to_toml_then_load_resolved_round_trips() {
    let mut configs: Vec<Config> =
        Preset::ALL.iter().map(|&p| resolve(p, &Overrides::default()).unwrap()).collect();
    let odd = Overrides {
        sets: vec![
            "sac.lr=1.2345678901234567e-7".to_string(),
            "sac.gamma=0.987654321".to_string(),
            "sac.target_entropy_scale=-0.3".to_string(),
            "sac.hidden=[7, 300, 1]".to_string(),
            "run.task=Humanoid-v5".to_string(),
        ],
        algo: Some(Algo::PeSac),
        seed: Some(i64::MAX as u64),
        ..Overrides::default()
    };
    configs.push(resolve(Preset::Paper, &odd).unwrap());
    for (i, config) in configs.iter().enumerate() {
        let text = config.to_toml().unwrap();
        let path = temp_file(&format!("round-trip-{i}"), &text);
        assert_eq!(&load_resolved(&path).unwrap(), config, "{text}");
    }
}

#[test]
fn load_resolved_is_strict() {
    let full = resolve(Preset::Smoke, &Overrides::default()).unwrap().to_toml().unwrap();

    let missing = full.replace("tau = 0.005\n", "");
    assert_ne!(missing, full);
    let path = temp_file("strict-missing", &missing);
    let err = load_resolved(&path).unwrap_err();
    assert!(matches!(err, ConfigError::MissingKey { .. }), "{err:?}");
    assert_contains(&err, &["`sac.tau`", &path.display().to_string(), "every key"]);

    // A key added after runs were written without it is the one exception: such a run
    // resumes with the value that reproduces what it did before the key existed.
    let older = full.replace("normalize_weights = false\n", "");
    assert_ne!(older, full);
    let config = load_resolved(&temp_file("older-run", &older)).unwrap();
    assert!(!config.reweight.normalize_weights);
    // So is the `[pipeline]` section as a whole: a run from before it stepped one actor.
    let start = full.find("[pipeline]").unwrap();
    let end = full[start..].find("\n\n").map_or(full.len(), |e| start + e + 2);
    let single = format!("{}{}", &full[..start], &full[end..]);
    assert!(!single.contains("[pipeline]") && single.contains("[run]"), "{single}");
    let config = load_resolved(&temp_file("before-pipeline", &single)).unwrap();
    let pipeline = &resolve(Preset::Fast, &Overrides::default()).unwrap().pipeline;
    assert_eq!(&config.pipeline, pipeline);
    let partial = full.replace("steps_per_actor = 1\n", "");
    let err = load_resolved(&temp_file("partial-pipeline", &partial)).unwrap_err();
    assert_contains(&err, &["`pipeline.steps_per_actor`"]);
    let newer = full.replace("normalize_weights = false", "normalize_weights = true");
    assert!(load_resolved(&temp_file("newer-run", &newer)).unwrap().reweight.normalize_weights);

    let path = temp_file("strict-unknown", &format!("{full}\n[planner]\nhorizon = 7\n"));
    let err = load_resolved(&path).unwrap_err();
    assert_contains(&err, &["unknown key `planner`", "sections:"]);

    let path = temp_file("strict-range", &full.replace("gamma = 0.99", "gamma = 2.0"));
    let err = load_resolved(&path).unwrap_err();
    assert_contains(&err, &["`sac.gamma` = 2", "(0, 1]"]);
}
