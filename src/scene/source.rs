//! A scene with the text it came from: loading, `--set` overrides, and the lines of
//! fields for error messages.

use std::path::{Path, PathBuf};

use super::Scene;
use crate::error::SceneError;

/// A scene with the text it came from, for error locations.
#[derive(Clone, Debug)]
pub struct SceneSource {
    /// The scene file.
    pub path: PathBuf,
    /// Its text.
    pub text: String,
    /// The scene, overrides applied.
    pub scene: Scene,
}

impl SceneSource {
    /// Reads and parses a scene file (no validation yet).
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|error| SceneError::Io {
            file: path.to_owned(),
            error,
        })?;
        Self::parse(path, text)
    }

    /// Parses scene text; `path` names it in messages.
    pub fn parse(path: &Path, text: String) -> Result<Self, SceneError> {
        // `depth_m: 0.025` for an optional field, as well as `Some(0.025)`.
        let scene = ron::Options::default()
            .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
            .from_str::<Scene>(&text)
            .map_err(|e| SceneError::Syntax {
                file: path.to_owned(),
                line: e.position.line,
                column: e.position.col,
                message: e.code.to_string(),
            })?;
        Ok(Self {
            path: path.to_owned(),
            text,
            scene,
        })
    }

    /// An error about `field` (a dotted path), located in the file where possible.
    pub fn invalid(&self, field: &str, message: impl Into<String>) -> SceneError {
        SceneError::Invalid {
            file: self.path.clone(),
            line: locate_field(&self.text, field),
            field: field.to_owned(),
            message: message.into(),
        }
    }

    /// Applies `KEY=VALUE` overrides: `KEY` is the dotted path of a scalar field
    /// (list items by index, e.g. `probes.0.at.1`) or of an enum (`coupling.release`),
    /// `VALUE` a RON scalar of the field's type, or a variant with its fields
    /// (`Displacement(fraction: 0.5)`, `ContactLoss`).
    pub fn apply_overrides(&mut self, assignments: &[String]) -> Result<(), SceneError> {
        if assignments.is_empty() {
            return Ok(());
        }
        let mut tree = serde_json::to_value(&self.scene).expect("a scene serialises");
        for assignment in assignments {
            let fail = |message: String| SceneError::Override {
                assignment: assignment.clone(),
                message,
            };
            let (key, value) = assignment
                .split_once('=')
                .ok_or_else(|| fail("expected KEY=VALUE".into()))?;
            let slot = lookup_mut(&mut tree, key.trim()).map_err(fail)?;
            *slot = parse_like(slot, value.trim()).map_err(fail)?;
        }
        self.scene = serde_json::from_value(tree).map_err(|e| SceneError::Override {
            assignment: assignments.join(" "),
            message: e.to_string(),
        })?;
        Ok(())
    }
}

/// Follows a dotted path to a scalar in the serialised scene. Enum variants are
/// stepped through implicitly (`probes.0.at` reaches `probes[0].Pressure.at`).
fn lookup_mut<'a>(
    mut node: &'a mut serde_json::Value,
    path: &str,
) -> Result<&'a mut serde_json::Value, String> {
    use serde_json::Value;
    let mut walked = String::new();
    for part in path.split('.') {
        let is_variant = matches!(&*node, Value::Object(map)
            if map.len() == 1
                && !map.contains_key(part)
                && map.keys().all(|k| k.starts_with(char::is_uppercase)));
        if is_variant && let Value::Object(map) = node {
            node = map.values_mut().next().expect("one entry");
        }
        node = match node {
            Value::Object(map) => {
                let known: Vec<String> = map.keys().cloned().collect();
                map.get_mut(part).ok_or_else(|| {
                    format!(
                        "unknown field `{part}` after `{walked}`; known here: {}",
                        known.join(", ")
                    )
                })?
            }
            Value::Array(items) => {
                let len = items.len();
                let index: usize = part.parse().map_err(|_| {
                    format!("`{walked}` is a list: expected an index, got `{part}`")
                })?;
                items
                    .get_mut(index)
                    .ok_or_else(|| format!("`{walked}` has {len} items, no index {index}"))?
            }
            _ => return Err(format!("`{walked}` is a value, it has no field `{part}`")),
        };
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(part);
    }
    if node.is_array() || (node.is_object() && !is_enum(node)) {
        return Err(format!("`{path}` is not a scalar field"));
    }
    Ok(node)
}

/// An enum variant with fields, as serde writes it: one entry named by the variant.
fn is_enum(node: &serde_json::Value) -> bool {
    matches!(node, serde_json::Value::Object(map)
        if map.len() == 1 && map.keys().all(|k| k.starts_with(char::is_uppercase)))
}

/// `Variant(field: value, …)` as serde's value of an enum variant with fields, or
/// `None` when `text` is not of that form (a unit variant is a plain name).
fn parse_variant(text: &str) -> Option<Result<serde_json::Value, String>> {
    let (name, rest) = text.split_once('(')?;
    let name = name.trim();
    let is_name = name.starts_with(char::is_uppercase)
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if !is_name || !rest.trim_end().ends_with(')') {
        return None;
    }
    let fields = format!("({rest}");
    Some(
        ron::from_str::<serde_json::Value>(&fields)
            .map(|value| {
                serde_json::Value::Object([(name.to_owned(), value)].into_iter().collect())
            })
            .map_err(|e| format!("cannot read the fields of `{name}`: {}", e.code)),
    )
}

/// Parses `text` as a value of the same type as `current`.
fn parse_like(current: &serde_json::Value, text: &str) -> Result<serde_json::Value, String> {
    use serde_json::Value;
    // An enum: another variant, with its fields or (a plain name) without.
    if matches!(current, Value::String(_)) || is_enum(current) {
        if let Some(variant) = parse_variant(text) {
            return variant;
        }
        if is_enum(current) {
            return Ok(Value::String(text.trim_matches('"').to_owned()));
        }
    }
    match current {
        Value::Bool(_) => text
            .parse::<bool>()
            .map(Value::Bool)
            .map_err(|_| format!("expected true or false, got `{text}`")),
        Value::Number(n) if n.is_u64() => text
            .parse::<u64>()
            .map(Value::from)
            .map_err(|_| format!("expected a non-negative integer, got `{text}`")),
        Value::Number(_) => {
            let x: f64 = text
                .parse()
                .map_err(|_| format!("expected a number, got `{text}`"))?;
            serde_json::Number::from_f64(x)
                .map(Value::Number)
                .ok_or_else(|| format!("expected a finite number, got `{text}`"))
        }
        Value::String(_) => Ok(Value::String(text.trim_matches('"').to_owned())),
        // An optional number left out (`output.checkpoint_interval_s`).
        Value::Null if text == "None" => Ok(Value::Null),
        Value::Null => parse_like(&Value::from(0.5), text)
            .map_err(|e| format!("{e} (or None for an optional field)")),
        _ => Err("this field cannot be set".into()),
    }
}

/// Line (1-based) of the last component of a dotted `field` path in the scene text,
/// found by following the path's names in order; `None` when a name is not written
/// (a default value).
pub fn locate_field(text: &str, field: &str) -> Option<usize> {
    let mut from = 0;
    let mut found = None;
    // `walls.2.points`: the third `points` after `walls`.
    let mut skip = 0;
    for part in field.split('.') {
        if let Ok(index) = part.parse::<usize>() {
            skip = index;
            continue;
        }
        if part.is_empty() {
            continue;
        }
        for _ in 0..=skip {
            let at = find_key(&text[from..], part)? + from;
            found = Some(at);
            from = at + part.len();
        }
        skip = 0;
    }
    found.map(|at| text[..at].matches('\n').count() + 1)
}

/// Byte offset of `key` used as a field name (`key:` as a whole word) in `text`.
fn find_key(text: &str, key: &str) -> Option<usize> {
    let bytes = text.as_bytes();
    let mut start = 0;
    while let Some(rel) = text[start..].find(key) {
        let at = start + rel;
        let before_ok =
            at == 0 || !(bytes[at - 1].is_ascii_alphanumeric() || bytes[at - 1] == b'_');
        let rest = text[at + key.len()..].trim_start();
        // A map key is quoted: `"redeposition": (...)`.
        let rest = rest.strip_prefix('"').map_or(rest, str::trim_start);
        if before_ok && (rest.starts_with(':') || rest.starts_with('(')) {
            return Some(at);
        }
        start = at + key.len();
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locate_field_follows_the_path() {
        let text = "Scene(\n  numerics: Numerics(\n    time_step_s: 1e-4,\n    particle_spacing_m: -1,\n  ),\n)";
        assert_eq!(locate_field(text, "numerics.particle_spacing_m"), Some(4));
        assert_eq!(locate_field(text, "numerics.sound_speed_m_s"), None);
        let walls = "walls: [\n Wall(name: \"a\", points: []),\n Wall(name: \"b\", points: []),\n]";
        assert_eq!(locate_field(walls, "walls.1.points"), Some(3));
    }

    fn weir_case1() -> SceneSource {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/weir_case1.ron");
        SceneSource::load(&path).expect("the shipped scene loads")
    }

    #[test]
    fn an_enum_takes_another_variant_with_its_fields_and_back() {
        use crate::scene::Release;
        let mut source = weir_case1();
        assert_eq!(source.scene.coupling.release, Release::ContactLoss);
        source
            .apply_overrides(&["coupling.release=Displacement(fraction: 0.5)".into()])
            .unwrap();
        assert_eq!(
            source.scene.coupling.release,
            Release::Displacement { fraction: 0.5 }
        );
        source
            .apply_overrides(&["coupling.release.fraction=0.25".into()])
            .unwrap();
        assert_eq!(
            source.scene.coupling.release,
            Release::Displacement { fraction: 0.25 }
        );
        source
            .apply_overrides(&["coupling.release=ContactLoss".into()])
            .unwrap();
        assert_eq!(source.scene.coupling.release, Release::ContactLoss);
        // A variant that does not exist, and fields that are not RON, are refused.
        for (bad, needle) in [
            (
                "coupling.release=Distance(fraction: 0.5)",
                "unknown variant `Distance`",
            ),
            (
                "coupling.release=Displacement(fraction: )",
                "cannot read the fields",
            ),
            (
                "coupling.release=Displacement(share: 0.5)",
                "unknown field `share`",
            ),
        ] {
            let error = weir_case1().apply_overrides(&[bad.into()]).unwrap_err();
            assert!(error.to_string().contains(needle), "{bad}: {error}");
        }
        // A string field keeps a text with brackets as it is.
        let mut source = weir_case1();
        source.apply_overrides(&["name=case (b)".into()]).unwrap();
        assert_eq!(source.scene.name, "case (b)");
    }
}
