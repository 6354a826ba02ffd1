//! Loading experiment configs (`configs/*.toml`) into [`RunConfig`]: serde with unknown keys
//! rejected, errors naming the file and the key, and a check of the network widths against
//! the arm's observation (6) and action (2) sizes.

use std::path::{Path, PathBuf};

use crate::rl::train::RunConfig;

/// Errors reading a config file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("reading config {path}: {source}")]
    Read {
        /// The config file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML of a [`RunConfig`].
    #[error("config {path}: {message}")]
    Parse {
        /// The config file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// A value out of its range, or inconsistent with another key.
    #[error("config {path}: {key} = {value}: {reason}")]
    Invalid {
        /// The config file.
        path: PathBuf,
        /// The key at fault, dotted (`sac.gamma`).
        key: &'static str,
        /// Its value, as written.
        value: String,
        /// What the key requires.
        reason: String,
    },
}

/// Parses config text; `path` only names the source in errors.
pub fn parse_config(text: &str, path: &Path) -> Result<RunConfig, ConfigError> {
    let config: RunConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
        path: path.to_path_buf(),
        // toml's message names the key ("unknown field `actvation`, expected ...") and shows
        // the line.
        message: e.to_string(),
    })?;
    // The SAC ranges (and the replay memory's size bound) before anything is built.
    config.sac.validate().map_err(|e| ConfigError::Parse {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    // Every size of the networks, before anything is allocated for them.
    for (net, spec) in [("actor", &config.actor), ("critic", &config.critic)] {
        spec.check_sizes().map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            message: format!("{net}: {e}"),
        })?;
    }
    let n = config.env.n_links;
    let (obs, act) = (4 + n, n);
    let invalid = |key, value: usize, reason: String| ConfigError::Invalid {
        path: path.to_path_buf(),
        key,
        value: value.to_string(),
        reason,
    };
    if config.actor.input != obs {
        return Err(invalid(
            "actor.input",
            config.actor.input,
            format!("the arm's observation has {obs} values"),
        ));
    }
    if config.critic.input != obs + act {
        return Err(invalid(
            "critic.input",
            config.critic.input,
            format!(
                "observation ({obs}) ++ action ({act}) has {} values",
                obs + act
            ),
        ));
    }
    if config.name.is_empty() || config.name.contains(['/', '\\']) {
        return Err(ConfigError::Invalid {
            path: path.to_path_buf(),
            key: "name",
            value: format!("{:?}", config.name),
            reason: "must be a non-empty file name (it names the run directory)".into(),
        });
    }
    Ok(config)
}

/// Reads and parses a config file.
pub fn load_config(path: &Path) -> Result<RunConfig, ConfigError> {
    let text = crate::input::read_text(path).map_err(|source| ConfigError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_config(&text, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    const CONFIGS: [&str; 9] = [
        "sac",
        "qsac_actor",
        "qsac_actor_amplitude",
        "qsac_actor_small_critic",
        "qsac_critic",
        "sac_3k",
        "sac_270k",
        "full_qsac",
        "full_qsac_paper_count",
    ];

    #[test]
    fn every_shipped_config_parses() {
        for name in CONFIGS {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("configs/{name}.toml"));
            let c = load_config(&path).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(c.name, name);
            assert_eq!(c.sac, crate::rl::sac::SacConfig::default());
        }
    }

    #[test]
    fn unknown_keys_and_bad_widths_name_the_key_and_file() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/sac.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let bad = text.replace("gamma = 0.99", "gamma = 0.99\ngama = 0.9");
        let e = parse_config(&bad, Path::new("x/bad.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("gama") && e.contains("x/bad.toml"), "{e}");
        let bad = text.replace("[train]", "[train]\nepisodez = 3");
        let e = parse_config(&bad, Path::new("b.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("episodez"), "{e}");
        let bad = text.replacen("input = 8", "input = 7", 1);
        let e = parse_config(&bad, Path::new("c.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("critic.input") && e.contains("c.toml"), "{e}");
        let bad = text.replace("units = 7 }", "units = 7, actvation = \"relu\" }");
        let e = parse_config(&bad, Path::new("d.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("actvation"), "{e}");
    }
}
