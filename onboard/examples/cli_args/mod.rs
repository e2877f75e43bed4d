//! Positional arguments the diagnostic examples share (`ee_breakdown`, `sensing_arrivals`,
//! `window_use`): one parser each, so the three name a bad value the same way.

use anyhow::Context;
use shared::ScenarioSet;

/// N, the number of scenarios: 200 when absent, else a positive integer.
pub fn scenario_count(arg: Option<&String>) -> anyhow::Result<u64> {
    match arg {
        None => Ok(200),
        Some(s) => s
            .parse()
            .ok()
            .filter(|&n| n > 0)
            .with_context(|| format!("N (scenarios) must be a positive integer, got `{s}`")),
    }
}

/// SET: `validation` when absent (design choices), else `validation` or `test`.
#[allow(dead_code)] // `ee_breakdown` reads its set from EE_SET.
pub fn scenario_set(arg: Option<&str>) -> anyhow::Result<ScenarioSet> {
    match arg {
        None | Some("validation") => Ok(ScenarioSet::Validation),
        Some("test") => Ok(ScenarioSet::Test),
        Some(other) => anyhow::bail!("SET must be `validation` or `test`, got `{other}`"),
    }
}
