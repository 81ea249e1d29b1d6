//! Finding, reading and parsing a profile: name or path resolution, `--set`
//! overrides applied to the TOML document (comments kept), and errors blamed
//! on the file, line and dotted key.

use super::*;

/// A loaded profile with where it came from and its effective TOML text.
#[derive(Debug, Clone)]
pub struct LoadedProfile {
    pub profile: Profile,
    /// Where it was read from (`<embedded>` for the built-in default).
    pub source: String,
    /// The path on disk, when there is one (needed to save back into it).
    pub path: Option<PathBuf>,
    /// The effective TOML document (file plus overrides), comments kept.
    pub text: String,
}

impl LoadedProfile {
    /// SHA-256 of the effective TOML text, hex.
    pub fn hash_hex(&self) -> String {
        let digest = Sha256::digest(self.text.as_bytes());
        digest.iter().map(|b| format!("{b:02x}")).collect()
    }
}

/// Find a profile by name (in `profiles/`, next to the current directory or the
/// executable) or by path. The default name falls back to the embedded copy.
pub fn resolve(name_or_path: &str) -> Result<(String, Option<PathBuf>, String), ProfileError> {
    let as_path = Path::new(name_or_path);
    let looks_like_path = name_or_path.contains('/') || name_or_path.ends_with(".toml");
    let mut candidates: Vec<PathBuf> = Vec::new();
    if looks_like_path {
        candidates.push(as_path.to_path_buf());
    } else {
        // The rig's own profile of that name (made by its first save), first.
        if let Some(dir) = super::edit::rig_profiles_dir() {
            candidates.push(dir.join(format!("{name_or_path}.toml")));
        }
        candidates.push(Path::new("profiles").join(format!("{name_or_path}.toml")));
        if let Ok(dir) = std::env::var("BALLSTRIKER_PROFILES") {
            candidates.push(Path::new(&dir).join(format!("{name_or_path}.toml")));
        }
        candidates.push(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("profiles")
                .join(format!("{name_or_path}.toml")),
        );
    }
    for c in &candidates {
        // Anything at a candidate path must be a readable regular file: a
        // folder or a device there is named as such, not as "no such file".
        if std::fs::metadata(c).is_ok() || looks_like_path {
            let text = crate::inputs::read_config(c).map_err(ProfileError::Path)?;
            return Ok((c.display().to_string(), Some(c.clone()), text));
        }
    }
    if !looks_like_path && name_or_path == DEFAULT_PROFILE {
        return Ok(("<embedded>".into(), None, EMBEDDED_DEFAULT.to_string()));
    }
    if as_path.is_dir() {
        return Err(ProfileError::Path(crate::inputs::PathError::IsDir {
            path: crate::inputs::clip(name_or_path),
        }));
    }
    Err(ProfileError::NotFound {
        name: crate::inputs::clip(name_or_path),
        looked: crate::inputs::clip_to(
            &candidates
                .iter()
                .map(|c| c.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
            400,
        ),
    })
}

/// Load, override and validate a profile by name or path.
pub fn load(name_or_path: &str, overrides: &[String]) -> Result<LoadedProfile, ProfileError> {
    let (source, path, text) = resolve(name_or_path)?;
    let mut loaded = parse_with_overrides(&text, &source, overrides)?;
    loaded.path = path;
    Ok(loaded)
}

/// Parse a profile's text (for `source`, used in messages) with no overrides.
pub fn parse(text: &str, source: &str) -> Result<LoadedProfile, ProfileError> {
    parse_with_overrides(text, source, &[])
}

pub(super) fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// Parse `text`, apply `section.key=value` overrides, deserialize and validate.
pub fn parse_with_overrides(
    text: &str,
    source: &str,
    overrides: &[String],
) -> Result<LoadedProfile, ProfileError> {
    let mut doc: toml_edit::DocumentMut =
        text.parse()
            .map_err(|e: toml_edit::TomlError| ProfileError::Syntax {
                file: source.into(),
                line: e.span().map(|s| line_of(text, s.start)).unwrap_or(1),
                message: e.message().to_string(),
            })?;
    let mut overridden: Vec<String> = Vec::new();
    for ov in overrides {
        let key = apply_override(&mut doc, ov)?;
        overridden.push(key);
    }
    let effective = doc.to_string();
    let de = toml::Deserializer::new(&effective);
    let profile: Profile = match serde_path_to_error::deserialize(de) {
        Ok(p) => p,
        Err(err) => {
            let path = err.path().to_string();
            let inner = err.into_inner();
            let line = inner
                .span()
                .map(|s| line_of(&effective, s.start))
                .unwrap_or(1);
            let message = crate::inputs::clip_to(inner.message(), 200);
            let key = if path == "." || path.is_empty() {
                "<root>".to_string()
            } else {
                path
            };
            // serde_path_to_error reports a missing field at its parent; name it fully.
            let key = match message.strip_prefix("missing field `") {
                Some(rest) => {
                    let field = rest.trim_end_matches('`');
                    if key == "<root>" {
                        field.to_string()
                    } else {
                        format!("{key}.{field}")
                    }
                }
                None => match message.strip_prefix("unknown field `") {
                    Some(rest) => {
                        let field = rest.split('`').next().unwrap_or(rest);
                        if key.ends_with(field) {
                            key
                        } else if key == "<root>" {
                            field.to_string()
                        } else {
                            format!("{key}.{field}")
                        }
                    }
                    None => key,
                },
            };
            return Err(blame(source, &overridden, key, line, message));
        }
    };
    let checked_doc: toml_edit::ImDocument<&str> = toml_edit::ImDocument::parse(effective.as_str())
        .map_err(|e| ProfileError::Syntax {
            file: source.into(),
            line: 1,
            message: e.message().to_string(),
        })?;
    if let Err((key, message)) = validate(&profile) {
        let line = key_line(&checked_doc, &effective, &key).unwrap_or(1);
        return Err(blame(source, &overridden, key, line, message));
    }
    Ok(LoadedProfile {
        profile,
        source: source.into(),
        path: None,
        text: effective,
    })
}

pub(super) fn blame(
    source: &str,
    overridden: &[String],
    key: String,
    line: usize,
    message: String,
) -> ProfileError {
    if overridden.contains(&key) {
        return ProfileError::Override { key, message };
    }
    // A field of the key overridden (an uncertainty entry's `min`): the
    // --set that gave it.
    if let Some(ov) = overridden.iter().rev().find(|o| {
        o.strip_prefix(key.as_str())
            .is_some_and(|r| r.starts_with('.'))
    }) {
        return ProfileError::Override {
            key: ov.clone(),
            message,
        };
    }
    // A rule between keys of one section that a --set broke (the torque
    // limit against a lowered max_voltage_v): the --set is blamed, the key
    // it conflicts with named with its line.
    let section = key.split('.').next().unwrap_or(&key);
    if let Some(ov) = overridden
        .iter()
        .rev()
        .find(|o| o.split('.').next() == Some(section))
    {
        return ProfileError::Override {
            key: ov.clone(),
            message: format!("conflicts with {key} ({source}:{line}): {message}"),
        };
    }
    ProfileError::Invalid {
        file: source.into(),
        line,
        key,
        message,
    }
}

/// The line a dotted key's value is on, from the parsed document's spans.
pub(super) fn key_line(doc: &toml_edit::ImDocument<&str>, text: &str, key: &str) -> Option<usize> {
    let mut item: &toml_edit::Item = doc.as_item();
    let mut last_span = None;
    // Uncertainty entries are keyed by a whole dotted key, quoted.
    let parts: Vec<&str> = match key.strip_prefix("uncertainty.") {
        Some(rest) => vec!["uncertainty", rest],
        None => key.split('.').collect(),
    };
    for part in parts {
        let table = item.as_table_like()?;
        let (k, v) = table.get_key_value(part)?;
        last_span = v.span().or_else(|| k.span()).or(last_span);
        item = v;
    }
    last_span.map(|s| line_of(text, s.start))
}

/// Apply one `section.key=value` override to the document. The key must exist
/// already (a typo must not silently add a key); the value is parsed as a TOML
/// value, or taken as a string when it does not parse as one.
pub(super) fn apply_override(
    doc: &mut toml_edit::DocumentMut,
    spec: &str,
) -> Result<String, ProfileError> {
    let (key, value) = spec.split_once('=').ok_or_else(|| ProfileError::Override {
        key: crate::inputs::clip(spec),
        message: "expected section.key=value".into(),
    })?;
    let key = key.trim().to_string();
    let value = value.trim();
    let full_key = key.clone();
    // Errors echo the key at a readable length; the full key is returned.
    let key = crate::inputs::clip_to(&key, 120);
    let parts: Vec<&str> = full_key.split('.').collect();
    if parts.len() < 2 || parts.iter().any(|p| p.is_empty()) {
        return Err(ProfileError::Override {
            key,
            message: "expected section.key=value".into(),
        });
    }
    if parts[0] == "uncertainty" {
        let existing = uncertainty_field(doc, &key, &parts[1..])?;
        set_value(existing, &key, value)?;
        return Ok(full_key);
    }
    let mut item: &mut toml_edit::Item = doc.as_item_mut();
    for part in &parts[..parts.len() - 1] {
        item = match item.as_table_like_mut().and_then(|t| t.get_mut(part)) {
            Some(i) => i,
            None => {
                return Err(ProfileError::Override {
                    key: key.clone(),
                    message: format!("no section '{}' in the profile", crate::inputs::clip(part)),
                })
            }
        };
    }
    let leaf = parts[parts.len() - 1];
    let table = item
        .as_table_like_mut()
        .ok_or_else(|| ProfileError::Override {
            key: key.clone(),
            message: "not a section".into(),
        })?;
    let existing = table.get_mut(leaf).ok_or_else(|| ProfileError::Override {
        key: key.clone(),
        message: "no such key in the profile".into(),
    })?;
    set_value(existing, &key, value)?;
    Ok(full_key)
}

/// An `[uncertainty]` entry's field: the entries are keyed by a whole
/// dotted profile key (`"camera2.latency_s" = { min = …, max = … }`), so
/// `uncertainty.camera2.latency_s.min` is the entry `camera2.latency_s`
/// and its field `min`.
fn uncertainty_field<'d>(
    doc: &'d mut toml_edit::DocumentMut,
    key: &str,
    rest: &[&str],
) -> Result<&'d mut toml_edit::Item, ProfileError> {
    let err = |message: String| ProfileError::Override {
        key: key.to_string(),
        message,
    };
    let table = doc
        .as_item_mut()
        .as_table_like_mut()
        .and_then(|t| t.get_mut("uncertainty"))
        .and_then(|i| i.as_table_like_mut())
        .ok_or_else(|| err("the profile has no [uncertainty] section".into()))?;
    let Some(n) = (1..=rest.len())
        .rev()
        .find(|&n| table.contains_key(&rest[..n].join(".")))
    else {
        return Err(err(format!(
            "no uncertainty entry for '{}' (entries are keyed by a profile key, e.g. uncertainty.camera.latency_s.min)",
            crate::inputs::clip(&rest.join("."))
        )));
    };
    let entry_key = rest[..n].join(".");
    let entry = table
        .get_mut(&entry_key)
        .and_then(|i| i.as_table_like_mut())
        .ok_or_else(|| err(format!("uncertainty entry '{entry_key}' is not a table")))?;
    let fields: Vec<String> = entry.iter().map(|(k, _)| k.to_string()).collect();
    let example = fields.first().map_or("min", String::as_str);
    match &rest[n..] {
        [] => Err(err(format!(
            "an uncertainty entry is a spread ({{ {} }}), not one number: set one of its fields, e.g. --set uncertainty.{entry_key}.{example}=…",
            fields.join(", ")
        ))),
        [field] => entry.get_mut(field).ok_or_else(|| {
            err(format!(
                "uncertainty entry '{entry_key}' has no field '{}' (it has {})",
                crate::inputs::clip(field),
                fields.join(", ")
            ))
        }),
        _ => Err(err(format!(
            "uncertainty entry '{entry_key}' has no field '{}'",
            crate::inputs::clip(&rest[n..].join("."))
        ))),
    }
}

/// Replace an existing key's value with `value`, typed as the key is.
fn set_value(existing: &mut toml_edit::Item, key: &str, value: &str) -> Result<(), ProfileError> {
    let key = key.to_string();
    // Numbers first, in Rust's reading (which accepts `NaN`, `inf` and 1e400
    // as well as TOML's `nan`): a profile value is a finite number, so a
    // number that is not finite is refused here, whatever its spelling.
    let numeric_key = existing.as_float().is_some() || existing.as_integer().is_some();
    if let Ok(x) = value.parse::<f64>() {
        if !x.is_finite() {
            return Err(ProfileError::Override {
                key,
                message: format!(
                    "'{}' is not a finite number (profile values are finite; 1e308 is the largest)",
                    crate::inputs::clip(value)
                ),
            });
        }
    }
    let mut parsed: toml_edit::Value = match value.parse::<toml_edit::Value>() {
        Ok(v) => v,
        // A plain decimal TOML does not take (e.g. "1.", ".5", "5e") is still a number.
        Err(_) if numeric_key && value.parse::<f64>().is_ok() => {
            toml_edit::Value::from(value.parse::<f64>().unwrap_or_default())
        }
        Err(_) if numeric_key => {
            return Err(ProfileError::Override {
                key,
                message: format!("expected a number, got '{}'", crate::inputs::clip(value)),
            })
        }
        Err(_) => toml_edit::Value::from(value),
    };
    if numeric_key
        && !matches!(
            parsed,
            toml_edit::Value::Float(_) | toml_edit::Value::Integer(_)
        )
    {
        return Err(ProfileError::Override {
            key,
            message: format!("expected a number, got '{}'", crate::inputs::clip(value)),
        });
    }
    // An integer given for a float key stays a float (e.g. --set ball.mass_kg=1).
    if let (Some(_), toml_edit::Value::Integer(i)) = (existing.as_float(), &parsed) {
        parsed = toml_edit::Value::from(*i.value() as f64);
    }
    if let Some(old) = existing.as_value() {
        let decor = old.decor().clone();
        *parsed.decor_mut() = decor;
    }
    *existing = toml_edit::Item::Value(parsed);
    Ok(())
}
