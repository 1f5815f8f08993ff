//! Declared configuration (ABI 1.2): the keys a plugin takes, their types,
//! defaults, units and one-line docs, and the checks a host makes with
//! them before `create` — an unknown key (with the nearest declared name),
//! a value of the wrong type, a required key left out.

use crate::raw;

/// The type of a declared key's value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConfigType {
    /// A number (TOML float or integer).
    Float,
    /// An integer.
    Int,
    /// `true` or `false`.
    Bool,
    /// A string.
    String,
    /// A file path (a string, relative to the workspace file).
    Path,
    /// An array of numbers.
    Floats,
    /// An array of strings.
    Strings,
    /// A table.
    Table,
    /// Any value.
    Any,
}

impl ConfigType {
    /// From the ABI's `CONFIG_*` byte.
    #[must_use]
    pub fn from_raw(b: u8) -> Option<Self> {
        Some(match b {
            raw::CONFIG_FLOAT => Self::Float,
            raw::CONFIG_INT => Self::Int,
            raw::CONFIG_BOOL => Self::Bool,
            raw::CONFIG_STRING => Self::String,
            raw::CONFIG_PATH => Self::Path,
            raw::CONFIG_FLOATS => Self::Floats,
            raw::CONFIG_STRINGS => Self::Strings,
            raw::CONFIG_TABLE => Self::Table,
            raw::CONFIG_ANY => Self::Any,
            _ => return None,
        })
    }

    /// Its name in the macro, in `trocar plugins --config` and in errors.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Float => "float",
            Self::Int => "int",
            Self::Bool => "bool",
            Self::String => "string",
            Self::Path => "path",
            Self::Floats => "floats",
            Self::Strings => "strings",
            Self::Table => "table",
            Self::Any => "any",
        }
    }

    /// Whether `v` is a value of this type.
    #[must_use]
    pub fn accepts(self, v: &toml::Value) -> bool {
        use toml::Value as V;
        match self {
            Self::Float => matches!(v, V::Float(_) | V::Integer(_)),
            Self::Int => matches!(v, V::Integer(_)),
            Self::Bool => matches!(v, V::Boolean(_)),
            Self::String | Self::Path => matches!(v, V::String(_)),
            Self::Floats => {
                matches!(v, V::Array(a) if a.iter().all(|x| matches!(x, V::Float(_) | V::Integer(_))))
            }
            Self::Strings => matches!(v, V::Array(a) if a.iter().all(toml::Value::is_str)),
            Self::Table => v.is_table(),
            Self::Any => true,
        }
    }
}

/// What a TOML value is, in words, for an error.
fn shape(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) => "an integer",
        toml::Value::Float(_) => "a number",
        toml::Value::Boolean(_) => "a boolean",
        toml::Value::Datetime(_) => "a date",
        toml::Value::Array(_) => "an array",
        toml::Value::Table(_) => "a table",
    }
}

/// One declared key.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigKey {
    /// Its name (a top-level key of the instance's `config`).
    pub name: String,
    /// The type of its value.
    pub value_type: ConfigType,
    /// It must be given.
    pub required: bool,
    /// The TOML text of its default, if it has one.
    pub default: Option<String>,
    /// Its unit (empty for none).
    pub unit: String,
    /// One line on what it does.
    pub doc: String,
}

impl ConfigKey {
    /// The default, parsed.
    ///
    /// # Errors
    /// A default that is not a TOML value of the key's type.
    pub fn default_value(&self) -> Result<Option<toml::Value>, String> {
        let Some(text) = &self.default else {
            return Ok(None);
        };
        let t: toml::Table = toml::from_str(&format!("v = {text}")).map_err(|e| {
            format!(
                "config key `{}`: the default `{text}` is not a TOML value ({})",
                self.name,
                e.message()
            )
        })?;
        let v = t
            .get("v")
            .cloned()
            .ok_or_else(|| format!("config key `{}`: the default `{text}` is empty", self.name))?;
        if !self.value_type.accepts(&v) {
            return Err(format!(
                "config key `{}`: the default `{text}` is {}, not a {}",
                self.name,
                shape(&v),
                self.value_type.name()
            ));
        }
        Ok(Some(v))
    }

    /// Checks the declaration itself: a default of the right type, and
    /// not both a default and `required`.
    ///
    /// # Errors
    /// What is wrong, naming the key.
    pub fn check_default(&self) -> Result<(), String> {
        if self.required && self.default.is_some() {
            return Err(format!(
                "config key `{}` is required and has a default",
                self.name
            ));
        }
        self.default_value().map(|_| ())
    }
}

/// One problem of an instance's configuration against the declared keys.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigProblem {
    /// The key it is about (`None`: the table as a whole, e.g. a required
    /// key left out).
    pub key: Option<String>,
    /// What is wrong and what to write instead.
    pub message: String,
}

/// The declared key nearest to `name`, if one is near enough to be a typo.
#[must_use]
pub fn suggest<'a>(name: &str, keys: &'a [ConfigKey]) -> Option<&'a str> {
    keys.iter()
        .map(|k| (strsim::jaro_winkler(name, &k.name), k.name.as_str()))
        .filter(|(score, _)| *score > 0.8)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, n)| n)
}

/// Checks `config` (an instance's own table, without `run` and `robot`)
/// against the declared `keys`: every key declared, every value of its
/// type, every required key present.
#[must_use]
pub fn validate(plugin: &str, keys: &[ConfigKey], config: &toml::Table) -> Vec<ConfigProblem> {
    let mut out = Vec::new();
    for (name, value) in config {
        match keys.iter().find(|k| &k.name == name) {
            None => {
                let hint = match suggest(name, keys) {
                    Some(s) => format!("did you mean `{s}`?"),
                    None if keys.is_empty() => format!("{plugin} takes no configuration"),
                    None => format!(
                        "it takes {}",
                        keys.iter()
                            .map(|k| format!("`{}`", k.name))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                };
                out.push(ConfigProblem {
                    key: Some(name.clone()),
                    message: format!(
                        "{plugin} has no config key `{name}`: {hint} (trocar plugins --config {plugin} lists them)"
                    ),
                });
            }
            Some(k) if !k.value_type.accepts(value) => out.push(ConfigProblem {
                key: Some(name.clone()),
                message: format!(
                    "`{name}` is {}; {plugin} takes a {} here{}",
                    shape(value),
                    k.value_type.name(),
                    if k.unit.is_empty() {
                        String::new()
                    } else {
                        format!(" (in {})", k.unit)
                    }
                ),
            }),
            Some(_) => {}
        }
    }
    for k in keys.iter().filter(|k| k.required) {
        if !config.contains_key(&k.name) {
            out.push(ConfigProblem {
                key: None,
                message: format!(
                    "{plugin} needs config key `{}` ({}: {})",
                    k.name,
                    k.value_type.name(),
                    k.doc
                ),
            });
        }
    }
    out
}

/// Adds the declared defaults of the keys `config` leaves out, so that a
/// plugin reads every declared key (C helpers need not know defaults).
pub fn fill_defaults(keys: &[ConfigKey], config: &mut toml::Table) {
    for k in keys {
        if config.contains_key(&k.name) {
            continue;
        }
        if let Ok(Some(v)) = k.default_value() {
            config.insert(k.name.clone(), v);
        }
    }
}

/// The keys as a table for people (`trocar plugins --config NAME`).
#[must_use]
pub fn table(keys: &[ConfigKey]) -> String {
    let rows: Vec<[String; 5]> = keys
        .iter()
        .map(|k| {
            [
                k.name.clone(),
                k.value_type.name().to_string(),
                match (&k.default, k.required) {
                    (Some(d), _) => d.clone(),
                    (None, true) => "(required)".into(),
                    (None, false) => "(none)".into(),
                },
                k.unit.clone(),
                k.doc.clone(),
            ]
        })
        .collect();
    let head = ["key", "type", "default", "unit", "description"];
    let mut w = head.map(str::len);
    for r in &rows {
        for (i, c) in r.iter().enumerate() {
            w[i] = w[i].max(c.chars().count());
        }
    }
    let line = |cells: [&str; 5]| {
        let mut s = String::new();
        for (i, c) in cells.iter().enumerate() {
            if i == 4 {
                s.push_str(c);
            } else {
                s.push_str(&format!("{c:<width$}  ", width = w[i]));
            }
        }
        s.trim_end().to_string() + "\n"
    };
    let mut out = line(head);
    for r in &rows {
        out.push_str(&line([&r[0], &r[1], &r[2], &r[3], &r[4]]));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(name: &str, t: ConfigType, default: Option<&str>) -> ConfigKey {
        ConfigKey {
            name: name.into(),
            value_type: t,
            required: false,
            default: default.map(str::to_string),
            unit: String::new(),
            doc: "a key".into(),
        }
    }

    #[test]
    fn a_typo_gets_the_nearest_key() {
        let keys = [
            key("interpolation_points", ConfigType::Int, Some("5")),
            key("gain", ConfigType::Float, Some("0.5")),
        ];
        let cfg: toml::Table = toml::from_str("interpolation_pionts = 5").unwrap_or_default();
        let p = validate("controller-x", &keys, &cfg);
        assert_eq!(p.len(), 1);
        assert!(
            p[0].message
                .contains("did you mean `interpolation_points`?"),
            "{}",
            p[0].message
        );
        let cfg: toml::Table = toml::from_str("colour = 5").unwrap_or_default();
        let p = validate("controller-x", &keys, &cfg);
        assert!(
            p[0].message
                .contains("it takes `interpolation_points`, `gain`")
        );
    }

    #[test]
    fn types_are_checked_and_ints_are_numbers() {
        let keys = [
            key("gain", ConfigType::Float, None),
            key("n", ConfigType::Int, None),
            key("q", ConfigType::Floats, None),
        ];
        let ok: toml::Table = toml::from_str("gain = 1\nn = 2\nq = [1, 2.5]").unwrap_or_default();
        assert!(validate("p", &keys, &ok).is_empty());
        let bad: toml::Table =
            toml::from_str("gain = \"1\"\nn = 2.5\nq = [1, \"x\"]").unwrap_or_default();
        let p = validate("p", &keys, &bad);
        assert_eq!(p.len(), 3, "{p:?}");
        assert!(
            p.iter()
                .any(|x| x.message == "`gain` is a string; p takes a float here")
        );
    }

    #[test]
    fn required_keys_and_defaults() {
        let mut req = key("script", ConfigType::Path, None);
        req.required = true;
        let keys = [req, key("gain", ConfigType::Float, Some("0.5"))];
        let mut cfg = toml::Table::new();
        let p = validate("p", &keys, &cfg);
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].key, None);
        fill_defaults(&keys, &mut cfg);
        assert_eq!(cfg.get("gain").and_then(toml::Value::as_float), Some(0.5));
        assert!(!cfg.contains_key("script"));
        let bad = key("gain", ConfigType::Float, Some("\"fast\""));
        assert!(bad.check_default().is_err());
        assert!(
            key("g", ConfigType::Floats, Some("[-1.0, 2]"))
                .check_default()
                .is_ok()
        );
    }
}
