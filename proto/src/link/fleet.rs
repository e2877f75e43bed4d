//! Fleet (domain) names and the files a fleet leaves on the host.

use std::path::Path;

use iceoryx2::prelude::SemanticString;

use super::LinkError;

/// A fleet: every service name and iceoryx2 file of a deployment or test carries it, so
/// several fleets on one host never collide. 1–40 characters of `[A-Za-z0-9_-]`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Fleet(String);

impl Fleet {
    /// Environment variable that names the fleet when no `--fleet` flag is given.
    pub const ENV: &'static str = "UAV_ISAC_FLEET";
    /// Fleet used when neither flag nor environment names one.
    pub const DEFAULT: &'static str = "default";

    /// Checks and wraps a fleet name.
    pub fn new(name: impl Into<String>) -> Result<Self, LinkError> {
        let name = name.into();
        let bad = |reason| {
            Err(LinkError::BadFleet {
                name: name.clone(),
                reason,
            })
        };
        if name.is_empty() {
            return bad("it is empty");
        }
        if name.len() > 40 {
            return bad("it is longer than 40 characters");
        }
        if !name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
        {
            return bad("only ASCII letters, digits, '_' and '-' are allowed");
        }
        Ok(Fleet(name))
    }

    /// The fleet from a `--fleet` flag value, else `UAV_ISAC_FLEET`, else `default`.
    pub fn resolve(flag: Option<&str>) -> Result<Self, LinkError> {
        match flag {
            Some(f) => Fleet::new(f),
            None => match std::env::var(Self::ENV) {
                Ok(v) if !v.is_empty() => Fleet::new(v),
                _ => Fleet::new(Self::DEFAULT),
            },
        }
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// Full service name of a topic: `uav-isac/<fleet>/<topic>`.
    pub fn service_name(&self, topic: &str) -> String {
        format!("uav-isac/{}/{}", self.0, topic)
    }

    /// Prefix of every iceoryx2 file of this fleet (in `/dev/shm` and the temp folder). It ends
    /// in a character no fleet name holds, so fleet `a` never matches fleet `a_b`'s files.
    pub fn file_prefix(&self) -> String {
        format!("uavisac_{}.", self.0)
    }
}

impl std::fmt::Display for Fleet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// `--fleet` for clap-based binaries (`#[command(flatten)] fleet: FleetArgs`).
#[derive(Debug, Clone, clap::Args)]
pub struct FleetArgs {
    // Parallel deployments and tests use distinct fleets.
    /// Fleet (iceoryx2 domain) to join; one per deployment.
    #[arg(long = "fleet", env = "UAV_ISAC_FLEET", default_value = Fleet::DEFAULT)]
    pub fleet: String,
}

impl FleetArgs {
    /// The checked fleet.
    pub fn fleet(&self) -> Result<Fleet, LinkError> {
        Fleet::new(self.fleet.clone())
    }
}

/// Removes every file this fleet's iceoryx2 resources left in `/dev/shm` and under the
/// iceoryx2 root folder (`/tmp/iceoryx2/`). Only for teardown when no process of the fleet runs
/// any more (tests, a crashed deployment). Returns the number of files removed.
pub fn remove_fleet_files(fleet: &Fleet) -> usize {
    let prefix = fleet.file_prefix();
    let mut n = remove_matching(Path::new("/dev/shm"), &prefix, false);
    // iceoryx2's root folder (`/tmp/iceoryx2/` on Linux), where service and node files live
    let cfg = iceoryx2::config::Config::default();
    let root = String::from_utf8_lossy(cfg.global.root_path().as_bytes()).into_owned();
    n += remove_matching(Path::new(&root), &prefix, true);
    n
}

fn remove_matching(dir: &Path, prefix: &str, recurse: bool) -> usize {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut n = 0;
    for e in rd.flatten() {
        let p = e.path();
        let is_dir = e.file_type().map(|t| t.is_dir()).unwrap_or(false);
        if is_dir {
            if recurse {
                n += remove_matching(&p, prefix, true);
            }
        } else if e.file_name().to_string_lossy().starts_with(prefix)
            && std::fs::remove_file(&p).is_ok()
        {
            n += 1;
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names() {
        let f = Fleet::new("test-1_a").unwrap();
        assert_eq!(
            f.service_name("transitions"),
            "uav-isac/test-1_a/transitions"
        );
        assert_eq!(f.file_prefix(), "uavisac_test-1_a.");
        // fleet `a`'s prefix does not match fleet `a_b`'s files
        let (a, a_b) = (Fleet::new("a").unwrap(), Fleet::new("a_b").unwrap());
        assert!(!a_b.file_prefix().starts_with(&a.file_prefix()));
        assert!(Fleet::new("").is_err());
        assert!(Fleet::new("a/b").is_err());
        assert!(Fleet::new("x".repeat(41)).is_err());
        assert_eq!(Fleet::resolve(Some("flag")).unwrap().as_str(), "flag");
    }
}
