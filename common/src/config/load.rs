//! [`resolve`] and [`load_resolved`]. Every layer (preset, file, `--set`) becomes a TOML
//! [`Table`], is checked against the preset's table (which has every key, so it doubles as the
//! schema), and is merged over the layers before it. Checking here, before serde, lets a
//! message name the dotted key, the layer, and the allowed keys or type.

use std::path::Path;

use toml::{Table, Value};

use super::{Algo, Config, ConfigError, MODEL_BASED, Overrides, Preset};

/// Resolves `preset` with `overrides` (see the [module docs](super)) and validates the result.
///
/// # Errors
/// [`ConfigError`] naming the key, the layer and the fix: an unreadable or invalid file, a
/// malformed `--set`, an unknown key, a wrong type, or a value [`Config::validate`] rejects.
pub fn resolve(preset: Preset, overrides: &Overrides) -> Result<Config, ConfigError> {
    let (schema, model_based) = preset.tables()?;
    check_table(&schema, &model_based, "", &format!("{} [{MODEL_BASED}]", preset.origin()))?;
    let mut layers = Vec::new();
    if let Some(path) = &overrides.file {
        let (partial, origin) = read_file(path)?;
        check_table(&schema, &partial, "", &origin)?;
        layers.push(partial);
    }
    for arg in &overrides.sets {
        let partial = parse_set(arg)?;
        check_table(&schema, &partial, "", &format!("--set `{arg}`"))?;
        layers.push(partial);
    }
    // The algorithm picks the defaults, so it is read from every layer before any is merged.
    let algo = overrides
        .algo
        .or_else(|| std::iter::once(&schema).chain(&layers).filter_map(run_algo).next_back());
    let mut table = schema;
    if algo.is_some_and(Algo::is_model_based) {
        merge(&mut table, model_based);
    }
    for partial in layers {
        merge(&mut table, partial);
    }
    let mut config = to_config(table, &format!("{} with overrides", preset.origin()))?;
    overrides.apply_explicit(&mut config.run);
    config.validate()?;
    Ok(config)
}

/// A layer's `run.algo`, when it sets a valid one (an invalid one is [`check_table`]'s error).
fn run_algo(layer: &Table) -> Option<Algo> {
    layer.get("run")?.get("algo")?.as_str()?.parse().ok()
}

/// Reads a full config, as [`Config::to_toml`] writes it to `RUN_DIR/config.toml`.
///
/// # Errors
/// As [`resolve`], and [`ConfigError::MissingKey`] for any key the file lacks, except a key
/// added since runs were written without it, which gets its old behaviour (`ADDED_KEYS`).
pub fn load_resolved(path: &Path) -> Result<Config, ConfigError> {
    // All presets share one shape, so any of them is the schema.
    let schema = Preset::default().table()?;
    let (mut table, origin) = read_file(path)?;
    check_table(&schema, &table, "", &origin)?;
    fill_added_keys(&mut table, &origin);
    check_complete(&schema, &table, "", &origin)?;
    let config = to_config(table, &origin)?;
    config.validate()?;
    Ok(config)
}

/// Parses TOML text from `origin` into a table.
pub(super) fn parse_text(text: &str, origin: &str) -> Result<Table, ConfigError> {
    text.parse::<Table>()
        .map_err(|e| ConfigError::Syntax { origin: origin.to_string(), message: e.to_string() })
}

/// Reads and parses a TOML file; returns the table and the origin string naming the file.
fn read_file(path: &Path) -> Result<(Table, String), ConfigError> {
    let text = std::fs::read_to_string(path)
        .map_err(|error| ConfigError::Read { path: path.to_path_buf(), error })?;
    let origin = format!("file {}", path.display());
    Ok((parse_text(&text, &origin)?, origin))
}

/// Turns `--set sac.lr=1e-3` into the partial table `{ sac = { lr = 1e-3 } }`.
fn parse_set(arg: &str) -> Result<Table, ConfigError> {
    let syntax_error = || ConfigError::SetSyntax { arg: arg.to_string() };
    let (key, raw) = arg.split_once('=').ok_or_else(syntax_error)?;
    let path: Vec<&str> = key.split('.').map(str::trim).collect();
    if path.iter().any(|segment| segment.is_empty()) {
        return Err(syntax_error());
    }
    let (first, rest) = path.split_first().ok_or_else(syntax_error)?;
    let mut node = parse_set_value(raw.trim());
    for segment in rest.iter().rev() {
        node = Value::Table(Table::from_iter([(segment.to_string(), node)]));
    }
    Ok(Table::from_iter([(first.to_string(), node)]))
}

/// A TOML value if the text is one, else the text as a string: `run.task=Hopper-v5` needs
/// no shell-quoted TOML quotes.
fn parse_set_value(raw: &str) -> Value {
    raw.parse::<Value>().unwrap_or_else(|_| Value::String(raw.to_string()))
}

/// Checks every key and value of `partial` against `schema`. `path` is the dotted key of
/// `schema` (`""` at the top).
fn check_table(
    schema: &Table,
    partial: &Table,
    path: &str,
    origin: &str,
) -> Result<(), ConfigError> {
    for (key, value) in partial {
        let dotted = join(path, key);
        let template =
            schema.get(key).ok_or_else(|| unknown_key(schema, path, key, &dotted, origin))?;
        check_value(template, value, &dotted, origin)?;
    }
    Ok(())
}

/// Checks one value against the preset's value at the same key.
fn check_value(
    template: &Value,
    value: &Value,
    key: &str,
    origin: &str,
) -> Result<(), ConfigError> {
    let ok = match (template, value) {
        (Value::Table(schema), Value::Table(partial)) => {
            check_table(schema, partial, key, origin)?;
            true
        }
        (Value::Array(items), Value::Array(given)) => {
            // An empty array in the preset would say nothing about its elements.
            if let Some(item_template) = items.first() {
                for (i, item) in given.iter().enumerate() {
                    check_value(item_template, item, &format!("{key}[{i}]"), origin)?;
                }
            }
            true
        }
        // Every integer of the schema is unsigned; serde would reject a negative one with a
        // message that names no key.
        (Value::Integer(_), Value::Integer(i)) => *i >= 0,
        // serde reads an integer as an f64, so `sac.gamma=1` needs no conversion here.
        (Value::Float(_), Value::Integer(_)) => true,
        (Value::String(_), Value::String(s)) if key == "run.algo" => s.parse::<Algo>().is_ok(),
        (template, given) => template.same_type(given),
    };
    if ok {
        Ok(())
    } else {
        Err(ConfigError::WrongType {
            key: key.to_string(),
            expected: expected(template, value, key),
            found: describe(value),
            origin: origin.to_string(),
        })
    }
}

/// Keys added to the schema after runs had been written without them, each with the value that
/// reproduces what those runs did before the key existed. A resolved config lacking one of
/// these was written by an older rewsac; it resumes with this value. Any other missing key is
/// still an error: only a key listed here has a value that is known to be the old behaviour.
/// The value is TOML text.
const ADDED_KEYS: &[(&str, &str, &str)] =
    &[("reweight", "normalize_weights", "false"), ("reweight", "optimizer", "\"adam\"")];

/// The `[pipeline]` section of a run written before it existed: one actor of one env step an
/// iteration, which is exactly how those runs stepped (and every preset's value).
const ADDED_PIPELINE: &str = "actors = 1\nsteps_per_actor = 1\nmode = \"sync\"\n\
                              max_staleness = 0\ndeadline_s = 600.0\n";

/// Fills the [`ADDED_KEYS`] and the `[pipeline]` section ([`ADDED_PIPELINE`]) an older run's
/// `config.toml` lacks, with a warning naming each.
fn fill_added_keys(table: &mut Table, origin: &str) {
    if !table.contains_key("pipeline")
        && let Ok(pipeline) = ADDED_PIPELINE.parse::<Table>()
    {
        tracing::warn!(
            "{origin} predates `[pipeline]`; reading it as one actor of one env step an \
             iteration, the way it ran"
        );
        table.insert("pipeline".to_string(), Value::Table(pipeline));
    }
    for &(section, key, old_behaviour) in ADDED_KEYS {
        let Some(Value::Table(section_table)) = table.get_mut(section) else { continue };
        if !section_table.contains_key(key) {
            tracing::warn!(
                "{origin} predates `{section}.{key}`; reading it as `{key} = {old_behaviour}`, \
                 the way it ran"
            );
            section_table.insert(key.to_string(), parse_set_value(old_behaviour));
        }
    }
}

/// Checks that `table` has every key of `schema` (types are [`check_table`]'s job).
fn check_complete(
    schema: &Table,
    table: &Table,
    path: &str,
    origin: &str,
) -> Result<(), ConfigError> {
    for (key, template) in schema {
        let dotted = join(path, key);
        match (template, table.get(key)) {
            (_, None) => {
                return Err(ConfigError::MissingKey { key: dotted, origin: origin.to_string() });
            }
            (Value::Table(schema), Some(Value::Table(sub))) => {
                check_complete(schema, sub, &dotted, origin)?;
            }
            _ => {}
        }
    }
    Ok(())
}

/// Writes `partial` over `target`, section by section (a partial `[sac]` keeps the other keys
/// of `[sac]`).
fn merge(target: &mut Table, partial: Table) {
    for (key, value) in partial {
        let slot = target.entry(key).or_insert_with(|| Value::Table(Table::new()));
        match (slot, value) {
            (Value::Table(target), Value::Table(partial)) => merge(target, partial),
            (slot, value) => *slot = value,
        }
    }
}

/// Deserialises a checked table. Failing here means the checks above missed something.
fn to_config(table: Table, origin: &str) -> Result<Config, ConfigError> {
    table
        .try_into()
        .map_err(|e| ConfigError::Schema { origin: origin.to_string(), message: e.to_string() })
}

fn join(path: &str, key: &str) -> String {
    if path.is_empty() { key.to_string() } else { format!("{path}.{key}") }
}

fn unknown_key(schema: &Table, path: &str, key: &str, dotted: &str, origin: &str) -> ConfigError {
    let names = schema.keys().map(String::as_str).collect::<Vec<_>>().join(", ");
    let mut hint = if path.is_empty() {
        format!("sections: {names}")
    } else {
        format!("keys of [{path}]: {names}")
    };
    // A top-level `seed = 3` is most likely `run.seed` written outside its section.
    if path.is_empty() {
        let home = schema.iter().find(|(_, v)| v.as_table().is_some_and(|t| t.contains_key(key)));
        if let Some((section, _)) = home {
            hint.push_str(&format!("; did you mean `{section}.{key}` (under [{section}])?"));
        }
    }
    ConfigError::UnknownKey { key: dotted.to_string(), origin: origin.to_string(), hint }
}

/// What is allowed where the preset has `template`, with the preset's value as an example.
fn expected(template: &Value, given: &Value, key: &str) -> String {
    match template {
        Value::Integer(_) if given.is_float() => {
            format!("an integer ≥ 0 (like {template}; no `.` or exponent)")
        }
        Value::Integer(_) => format!("an integer ≥ 0 (like {template})"),
        Value::Float(_) => format!("a number (like {template})"),
        Value::String(_) if key == "run.algo" => format!("one of {}", Algo::names().join(", ")),
        Value::String(_) => format!("a string (like {template})"),
        Value::Boolean(_) => "true or false".to_string(),
        Value::Array(items) => match items.first() {
            Some(Value::Integer(_)) => format!("an array of integers ≥ 0 (like {template})"),
            _ => format!("an array (like {template})"),
        },
        Value::Table(t) => {
            let keys = t.keys().map(String::as_str).collect::<Vec<_>>().join(", ");
            format!("a section (set one of its keys instead: {keys})")
        }
        Value::Datetime(_) => format!("a date-time (like {template})"),
    }
}

/// `a string ("abc")`, `an integer (-3)`, …
fn describe(value: &Value) -> String {
    let kind = match value {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a float",
        Value::Boolean(_) => "a boolean",
        Value::Datetime(_) => "a date-time",
        Value::Array(_) => "an array",
        Value::Table(_) => "a table",
    };
    format!("{kind} ({value})")
}
