//! The `--noise KEY=VALUE,...` argument (`eval`, `circuit eval`, `bench gradients`): parsed by
//! [`NoiseModel`]'s `FromStr`, after refusing a key given twice. The parser lets the last
//! value win, so `depolarizing=0.1,depolarizing=0.2` would silently run at 0.2; `readout`
//! sets both readout errors, so it also collides with `readout_p01` and `readout_p10`.

use qsac_circuits::NoiseModel;

/// The noise-model fields each `--noise` key sets.
fn fields(key: &str) -> &[&str] {
    match key {
        "readout" => &["readout_p01", "readout_p10"],
        "readout_p01" => &["readout_p01"],
        "readout_p10" => &["readout_p10"],
        _ => &[],
    }
}

/// The first key of `keys` that sets a field an earlier key set, with that earlier key.
pub fn repeated_key<'a>(keys: &[&'a str]) -> Option<(&'a str, &'a str)> {
    for (i, &key) in keys.iter().enumerate() {
        for &earlier in &keys[..i] {
            let overlap = earlier == key || fields(key).iter().any(|f| fields(earlier).contains(f));
            if overlap {
                return Some((earlier, key));
            }
        }
    }
    None
}

/// Parses `--noise` text (clap's `value_parser`): a repeated key is an error naming it.
pub fn parse(text: &str) -> Result<NoiseModel, String> {
    let keys: Vec<&str> = text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|item| item.split_once('=').map_or(item, |(k, _)| k).trim())
        .collect();
    if let Some((earlier, key)) = repeated_key(&keys) {
        return Err(if earlier == key {
            format!("the key {key:?} is given twice (each key once)")
        } else {
            format!("{key:?} sets what {earlier:?} already set (give one of them)")
        });
    }
    text.parse::<NoiseModel>().map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeated_and_overlapping_keys_are_refused() {
        assert!(parse("depolarizing=0.1,readout_p01=0.02,readout_p10=0.03").is_ok());
        let e = parse("depolarizing=0.1, depolarizing=0.2").unwrap_err();
        assert!(e.contains("\"depolarizing\" is given twice"), "{e}");
        let e = parse("readout=0.1,readout_p10=0.2").unwrap_err();
        assert!(e.contains("\"readout_p10\" sets what \"readout\""), "{e}");
        assert!(parse("depolarizing=2").is_err());
    }
}
