//! The numeric fields of one JSON row, read straight into tags and `f32` values without
//! building a `serde_json::Value` (the row's buffers are reused from row to row).

use serde::de::{DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};

/// The numeric fields of one row, flattened: tags in one string, values beside them.
#[derive(Debug, Default)]
pub(super) struct FlatRow {
    /// The tag of the field being read (`<stream>/<field>/...`).
    path: String,
    /// Every tag of the row, one after the other.
    tags: String,
    /// Each value's tag (a range of `tags`) and value.
    values: Vec<(usize, usize, f32)>,
    /// The top-level `env_step` and `env_steps`, exactly.
    env_step: Option<i64>,
    env_steps: Option<i64>,
}

impl FlatRow {
    /// Reads the JSON object `line` of `stream`; false (and nothing read) if it is not one.
    pub(super) fn read(&mut self, stream: &str, line: &[u8]) -> bool {
        self.path.clear();
        self.path.push_str(stream);
        self.tags.clear();
        self.values.clear();
        (self.env_step, self.env_steps) = (None, None);
        let mut de = serde_json::Deserializer::from_slice(line);
        let ok = Node { row: self, depth: 0 }.deserialize(&mut de).is_ok() && de.end().is_ok();
        if !ok {
            self.values.clear();
        }
        ok
    }

    /// The row's step: `env_step`, or `env_steps`.
    pub(super) fn step(&self) -> Option<i64> {
        self.env_step.or(self.env_steps)
    }

    pub(super) fn values(&self) -> impl Iterator<Item = (&str, f32)> {
        self.values.iter().map(|&(a, b, v)| (&self.tags[a..b], v))
    }

    fn number(&mut self, value: f32, exact: Option<i64>, depth: usize) {
        if depth == 1 {
            let field = self.path.rsplit_once('/').map_or("", |(_, f)| f);
            match field {
                "env_step" => self.env_step = exact,
                "env_steps" => self.env_steps = exact,
                _ => {}
            }
        }
        let start = self.tags.len();
        self.tags.push_str(&self.path);
        self.values.push((start, self.tags.len(), value));
    }
}

/// A JSON value inside a row, at `row.path`, `depth` objects and arrays down.
struct Node<'a> {
    row: &'a mut FlatRow,
    depth: usize,
}

impl<'de> DeserializeSeed<'de> for Node<'_> {
    type Value = ();

    fn deserialize<D: Deserializer<'de>>(self, de: D) -> Result<(), D::Error> {
        de.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for Node<'_> {
    type Value = ();

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a JSON object")
    }

    fn visit_bool<E: serde::de::Error>(self, _: bool) -> Result<(), E> {
        self.leaf()
    }

    fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<(), E> {
        self.number(v as f32, Some(v))
    }

    fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<(), E> {
        self.number(v as f32, i64::try_from(v).ok())
    }

    fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<(), E> {
        self.number(v as f32, None)
    }

    fn visit_str<E: serde::de::Error>(self, _: &str) -> Result<(), E> {
        self.leaf()
    }

    fn visit_unit<E: serde::de::Error>(self) -> Result<(), E> {
        self.leaf()
    }

    fn visit_none<E: serde::de::Error>(self) -> Result<(), E> {
        self.leaf()
    }

    fn visit_some<D: Deserializer<'de>>(self, de: D) -> Result<(), D::Error> {
        de.deserialize_any(self)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        if self.depth == 0 {
            return Err(serde::de::Error::custom("a row is a JSON object"));
        }
        let at = self.row.path.len();
        for index in 0usize.. {
            use std::fmt::Write as _;
            let _ = write!(self.row.path, "/{index}");
            let more = seq.next_element_seed(Node { row: self.row, depth: self.depth + 1 })?;
            self.row.path.truncate(at);
            if more.is_none() {
                break;
            }
        }
        Ok(())
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
        let at = self.row.path.len();
        while map.next_key_seed(Key { path: &mut self.row.path })?.is_some() {
            map.next_value_seed(Node { row: self.row, depth: self.depth + 1 })?;
            self.row.path.truncate(at);
        }
        Ok(())
    }
}

impl Node<'_> {
    fn leaf<E: serde::de::Error>(self) -> Result<(), E> {
        if self.depth == 0 {
            return Err(E::custom("a row is a JSON object"));
        }
        Ok(())
    }

    fn number<E: serde::de::Error>(self, value: f32, exact: Option<i64>) -> Result<(), E> {
        if self.depth == 0 {
            return Err(E::custom("a row is a JSON object"));
        }
        self.row.number(value, exact, self.depth);
        Ok(())
    }
}

/// An object's key: appended to the path as `/<key>`.
struct Key<'a> {
    path: &'a mut String,
}

impl<'de> DeserializeSeed<'de> for Key<'_> {
    type Value = ();

    fn deserialize<D: Deserializer<'de>>(self, de: D) -> Result<(), D::Error> {
        de.deserialize_str(self)
    }
}

impl<'de> Visitor<'de> for Key<'_> {
    type Value = ();

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a key")
    }

    fn visit_str<E: serde::de::Error>(self, key: &str) -> Result<(), E> {
        self.path.push('/');
        self.path.push_str(key);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(stream: &str, line: &str) -> (bool, Vec<(String, f32)>, Option<i64>) {
        let mut row = FlatRow::default();
        let ok = row.read(stream, line.as_bytes());
        (ok, row.values().map(|(t, v)| (t.to_string(), v)).collect(), row.step())
    }

    #[test]
    fn rows_flatten_to_tags() {
        let line = r#"{"env_step":5000,"meta":{"grad_norm":0.5,"sets":160,"ok":true},"name":"x",
            "returns":[1.5,-2],"none":null,"nested":[{"a":1},[2]],"big":1e300}"#;
        let (ok, values, step) = flat("weights", line);
        assert!(ok);
        assert_eq!(step, Some(5000));
        let expected = [
            ("weights/env_step", 5000.0),
            ("weights/meta/grad_norm", 0.5),
            ("weights/meta/sets", 160.0),
            ("weights/returns/0", 1.5),
            ("weights/returns/1", -2.0),
            ("weights/nested/0/a", 1.0),
            ("weights/nested/1/0", 2.0),
            ("weights/big", f32::INFINITY),
        ];
        let expected: Vec<(String, f32)> =
            expected.iter().map(|&(t, v)| (t.to_string(), v)).collect();
        assert_eq!(values, expected);
    }

    #[test]
    fn the_step_is_env_step_or_env_steps_at_the_top() {
        assert_eq!(flat("pipeline", r#"{"env_steps":7,"wall_s":1.0}"#).2, Some(7));
        assert_eq!(flat("s", r#"{"env_steps":7,"env_step":3}"#).2, Some(3));
        assert_eq!(flat("s", r#"{"inner":{"env_step":3}}"#).2, None);
        assert_eq!(flat("s", r#"{"env_step":-3}"#).2, Some(-3));
    }

    #[test]
    fn what_is_not_an_object_reads_nothing() {
        for line in ["[1,2]", "3", "\"x\"", "{\"a\":1", "{\"a\":1} x", ""] {
            let (ok, values, _) = flat("s", line);
            assert!(!ok && values.is_empty(), "{line}");
        }
    }
}
