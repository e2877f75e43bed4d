//! Profiles as overlays: `extends = "PARENT"` chains and `--set section.key=value` lines,
//! resolved into one [`TrainProfile`] and the text a run folder keeps as `profile.toml`.
//!
//! Each file is checked against the schema on its own (so an error names the file and its
//! line), then the chain is merged parent first, child over parent, key by key: nested tables
//! merge, values and arrays replace. `--set` lines land last, one at a time, each checked
//! against the schema as it lands, so an unknown key or a bad value names its line.

use std::path::{Path, PathBuf};

use super::{TrainError, TrainProfile};

/// Where a profile NAME (not a path) is looked up: `deploy/profiles/NAME.toml`.
pub const PROFILES_DIR: &str = "deploy/profiles";

/// A profile resolved from its file chain and `--set` lines.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedProfile {
    pub profile: TrainProfile,
    /// The files' names (stems), the named profile first, its root last.
    pub chain: Vec<String>,
    /// The `--set` lines in the order they landed.
    pub sets: Vec<String>,
}

impl ResolvedProfile {
    /// Resolves `spec` (a profile NAME in [`PROFILES_DIR`], or a path to a `.toml` file), then
    /// applies `sets` in order, then validates.
    pub fn resolve(spec: &Path, sets: &[String]) -> Result<Self, TrainError> {
        let (mut table, chain) = load_chain(&profile_path(spec))?;
        for line in sets {
            apply_set(&mut table, line)?;
        }
        let profile = into_profile(table).map_err(|e| profile_error("<resolved>", e))?;
        profile.validate()?;
        Ok(Self {
            profile,
            chain,
            sets: sets.to_vec(),
        })
    }

    /// The comment lines that head a resolved profile: the chain and the `--set` lines.
    pub fn header(&self) -> String {
        let mut h = format!(
            "# profile: {} (resolved: every field, defaults included)\n",
            self.chain.join(" -> ")
        );
        for s in &self.sets {
            h.push_str(&format!("# --set {s}\n"));
        }
        h
    }

    /// The resolved profile as TOML, headed by [`Self::header`]: what `server config` prints
    /// and a run folder's `profile.toml` holds.
    pub fn render(&self) -> Result<String, TrainError> {
        let body = toml::to_string(&self.profile).map_err(|e| profile_error("<resolved>", e))?;
        Ok(format!("{}\n{body}", self.header()))
    }

    /// One value of the resolved profile by its dotted key (`run.time_budget_s`): a string
    /// bare, anything else as TOML writes it.
    pub fn get(&self, key: &str) -> Result<String, TrainError> {
        let root =
            toml::Value::try_from(&self.profile).map_err(|e| profile_error("<resolved>", e))?;
        let mut at = &root;
        for (depth, part) in key.split('.').enumerate() {
            let table = at.as_table().filter(|_| !part.is_empty());
            at = table.and_then(|t| t.get(part)).ok_or_else(|| {
                let known = table.map_or_else(String::new, |t| {
                    let keys: Vec<&str> = t.keys().map(String::as_str).collect();
                    format!(" (known here: {})", keys.join(", "))
                });
                let prefix = key.split('.').take(depth).collect::<Vec<_>>().join(".");
                let place = if prefix.is_empty() {
                    "the profile".to_string()
                } else {
                    format!("`{prefix}`")
                };
                profile_error(
                    "--get",
                    format!("no key `{key}`: {place} has no `{part}`{known}"),
                )
            })?;
        }
        Ok(match at {
            toml::Value::String(s) => s.clone(),
            toml::Value::Table(t) => toml::to_string(t).unwrap_or_default(),
            other => other.to_string(),
        })
    }
}

/// `NAME` → `deploy/profiles/NAME.toml`; a path (a separator or a `.toml` ending) as given.
pub fn profile_path(spec: &Path) -> PathBuf {
    let s = spec.to_string_lossy();
    if s.contains(std::path::MAIN_SEPARATOR) || s.ends_with(".toml") {
        spec.to_path_buf()
    } else {
        Path::new(PROFILES_DIR).join(format!("{s}.toml"))
    }
}

fn profile_error(path: impl Into<String>, e: impl std::fmt::Display) -> TrainError {
    TrainError::Profile {
        path: path.into(),
        source: e.to_string().into(),
    }
}

fn stem(path: &Path) -> String {
    path.file_stem().map_or_else(
        || path.display().to_string(),
        |s| s.to_string_lossy().into(),
    )
}

/// Reads `path` and its parents; returns the merged table and the chain of names.
fn load_chain(path: &Path) -> Result<(toml::Table, Vec<String>), TrainError> {
    let mut chain = vec![stem(path)];
    let mut tables = Vec::new();
    let mut next = Some(path.to_path_buf());
    while let Some(path) = next.take() {
        let (table, parent) = read_one(&path, &chain)?;
        tables.push(table);
        if let Some(parent) = parent {
            let parent_path = path.with_file_name(format!("{parent}.toml"));
            if chain.contains(&parent) {
                chain.push(parent);
                return Err(profile_error(
                    path.display().to_string(),
                    format!("`extends` makes a cycle: {}", chain.join(" -> ")),
                ));
            }
            chain.push(parent);
            if !parent_path.is_file() {
                return Err(profile_error(
                    path.display().to_string(),
                    format!(
                        "`extends` names a missing profile {} (chain {})",
                        parent_path.display(),
                        chain.join(" -> ")
                    ),
                ));
            }
            next = Some(parent_path);
        }
    }
    let mut merged = toml::Table::new();
    for table in tables.into_iter().rev() {
        merge(&mut merged, table);
    }
    Ok((merged, chain))
}

/// ` (profiles there: a, b, …)` for an error about a file that is not there.
fn known_profiles(dir: &Path) -> String {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return String::new();
    };
    let mut names: Vec<String> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| stem(&p))
        .collect();
    names.sort();
    format!(" (profiles in {}: {})", dir.display(), names.join(", "))
}

/// One file: its own table (without `extends`), checked against the schema alone, and the
/// name of its parent.
fn read_one(path: &Path, chain: &[String]) -> Result<(toml::Table, Option<String>), TrainError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| {
        let chain = if chain.len() > 1 {
            format!(" (chain {})", chain.join(" -> "))
        } else {
            String::new()
        };
        let known = known_profiles(path.parent().unwrap_or(Path::new(".")));
        profile_error(shown.clone(), format!("{e}{chain}{known}"))
    })?;
    let mut table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| profile_error(shown.clone(), e))?;
    let parent = match table.remove("extends") {
        None => None,
        Some(toml::Value::String(name)) if !name.is_empty() && !name.contains(['/', '.']) => {
            Some(name)
        }
        Some(other) => {
            return Err(profile_error(
                shown,
                format!("`extends` must name a profile beside this one (\"default\"), got {other}"),
            ));
        }
    };
    // The schema check on the file's own text keeps the TOML error's line and snippet.
    toml::from_str::<TrainProfile>(&without_extends(&text)).map_err(|e| profile_error(shown, e))?;
    Ok((table, parent))
}

/// The text with its top-level `extends` line blanked (line numbers kept).
fn without_extends(text: &str) -> String {
    let mut top = true;
    let lines = text.lines().map(|line| {
        let t = line.trim_start();
        top &= !t.starts_with('[');
        let key = t.split('=').next().unwrap_or("").trim();
        if top && key == "extends" { "" } else { line }
    });
    lines.collect::<Vec<_>>().join("\n")
}

/// `over` into `base`: tables merge key by key, anything else replaces.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

fn into_profile(table: toml::Table) -> Result<TrainProfile, toml::de::Error> {
    toml::Value::Table(table).try_into()
}

/// A `--set section.key=value` line: the value as TOML, or as a bare string when it is not
/// TOML; refused when the profile it makes does not fit the schema.
fn apply_set(table: &mut toml::Table, line: &str) -> Result<(), TrainError> {
    let bad = |why: String| profile_error(format!("--set {line}"), why);
    let (key, raw) = line
        .split_once('=')
        .ok_or_else(|| bad("expected section.key=value".into()))?;
    let path: Vec<&str> = key.trim().split('.').collect();
    if path.iter().any(|p| p.is_empty()) || path.len() < 2 {
        return Err(bad(format!(
            "`{}` is not a dotted key such as run.time_budget_s",
            key.trim()
        )));
    }
    let value = parse_value(raw.trim());
    let (last, sections) = path.split_last().expect("two parts at least");
    let mut at = &mut *table;
    for section in sections {
        let entry = at
            .entry(section.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        at = entry
            .as_table_mut()
            .ok_or_else(|| bad(format!("`{section}` is a value, not a section")))?;
    }
    at.insert(last.to_string(), value);
    into_profile(table.clone()).map_err(|e| bad(e.to_string().trim().replace('\n', " ")))?;
    Ok(())
}

fn parse_value(raw: &str) -> toml::Value {
    format!("v = {raw}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir_with(files: &[(&str, &str)]) -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        for (name, text) in files {
            std::fs::write(dir.path().join(format!("{name}.toml")), text).unwrap();
        }
        dir
    }

    fn resolve(
        dir: &tempfile::TempDir,
        name: &str,
        sets: &[&str],
    ) -> Result<ResolvedProfile, String> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        ResolvedProfile::resolve(&dir.path().join(format!("{name}.toml")), &sets)
            .map_err(|e| format!("{:#}", anyhow::Error::from(e)))
    }

    #[test]
    fn a_chain_merges_child_over_parent_key_by_key() {
        let dir = dir_with(&[
            (
                "base",
                "[run]\nepisodes = 100\ntime_budget_s = 60\n[learner]\nbatch_size = 64\n",
            ),
            ("mid", "extends = \"base\"\n[run]\nepisodes = 50\n"),
            ("leaf", "extends = \"mid\"\n[learner]\nseed = 7\n"),
        ]);
        let r = resolve(&dir, "leaf", &[]).unwrap();
        assert_eq!(r.chain, ["leaf", "mid", "base"]);
        let p = &r.profile;
        assert_eq!((p.run.episodes, p.run.time_budget_s), (50, 60));
        assert_eq!((p.learner.batch_size, p.learner.seed), (64, 7));
        // Everything else is the schema's default.
        assert_eq!(
            p.run.eval_scenarios,
            TrainProfile::default().run.eval_scenarios
        );
    }

    #[test]
    fn a_cycle_or_a_missing_parent_names_the_chain() {
        let dir = dir_with(&[
            ("x", "extends = \"y\"\n"),
            ("y", "extends = \"x\"\n"),
            ("lost", "extends = \"mid\"\n"),
            ("mid", "extends = \"gone\"\n"),
        ]);
        let e = resolve(&dir, "x", &[]).unwrap_err();
        assert!(e.contains("x -> y -> x"), "{e}");
        let e = resolve(&dir, "lost", &[]).unwrap_err();
        assert!(
            e.contains("lost -> mid -> gone") && e.contains("gone.toml"),
            "{e}"
        );
    }

    #[test]
    fn each_file_is_checked_alone_with_its_line() {
        let dir = dir_with(&[
            ("base", "[run]\nepisodes = 100\n"),
            ("bad", "extends = \"base\"\n\n[run]\nepisodez = 5\n"),
            ("inner", "[run]\nextends = \"base\"\n"),
        ]);
        let e = resolve(&dir, "bad", &[]).unwrap_err();
        assert!(
            e.contains("bad.toml") && e.contains("episodez") && e.contains("line 4"),
            "{e}"
        );
        // `extends` belongs at the top, not in a section.
        let e = resolve(&dir, "inner", &[]).unwrap_err();
        assert!(e.contains("extends"), "{e}");
    }

    #[test]
    fn set_lines_are_typed_by_the_schema_and_refused_by_name() {
        let dir = dir_with(&[("base", "[run]\nepisodes = 100\n")]);
        let r = resolve(
            &dir,
            "base",
            &[
                "run.time_budget_s=60",
                "run.preset=guided",
                "learner.lr = 0.001",
            ],
        )
        .unwrap();
        assert_eq!(r.profile.run.time_budget_s, 60);
        assert_eq!(r.profile.run.preset, shared::Preset::Guided);
        assert_eq!(r.profile.learner.lr, 0.001);
        for (line, says) in [
            ("run.nope=1", "nope"),
            ("run.episodes=many", "run.episodes=many"),
            ("run.preset=\"nowhere\"", "nowhere"),
            ("runs.episodes=1", "runs"),
            ("episodes=1", "dotted key"),
            ("run.episodes", "section.key=value"),
            ("run.episodes.x=1", "run.episodes.x=1"),
        ] {
            let e = resolve(&dir, "base", &[line]).unwrap_err();
            assert!(
                e.contains(&format!("--set {line}")) && e.contains(says),
                "{line}: {e}"
            );
        }
        // The whole profile is still validated after the lines land.
        let e = resolve(&dir, "base", &["run.episodes=0"]).unwrap_err();
        assert!(e.contains("run.episodes"), "{e}");
    }

    #[test]
    fn the_rendered_text_reads_back_as_the_same_profile() {
        let dir = dir_with(&[
            ("base", "[run]\nepisodes = 100\n"),
            ("leaf", "extends = \"base\"\n[learner]\nseed = 3\n"),
        ]);
        let r = resolve(&dir, "leaf", &["run.time_budget_s=90"]).unwrap();
        let text = r.render().unwrap();
        assert!(text.starts_with("# profile: leaf -> base"), "{text}");
        assert!(text.contains("# --set run.time_budget_s=90\n"), "{text}");
        assert_eq!(TrainProfile::from_toml(&text).unwrap(), r.profile);
        assert_eq!(r.get("run.time_budget_s").unwrap(), "90");
        assert_eq!(r.get("run.preset").unwrap(), "paper");
        let e = format!("{:#}", anyhow::Error::from(r.get("run.nope").unwrap_err()));
        assert!(e.contains("run.nope") && e.contains("episodes"), "{e}");
    }

    #[test]
    fn a_name_is_looked_up_among_the_profiles() {
        assert_eq!(
            profile_path(Path::new("smoke")),
            Path::new("deploy/profiles/smoke.toml")
        );
        assert_eq!(profile_path(Path::new("x/y.toml")), Path::new("x/y.toml"));
        assert_eq!(profile_path(Path::new("y.toml")), Path::new("y.toml"));
    }
}
