//! How a figure names an identifier: words instead of `snake_case`, acronyms in capitals, a
//! seed or batch suffix as a clause.

/// How a figure names an identifier: `parameter_shift` is "parameter shift", `qsac_actor_s0`
/// "QSAC actor, seed 0", `full_qsac_b32` "full QSAC, batch 32", `sac_3k` "SAC 3k". Text that
/// is already words (it has a space, or no underscore and no acronym) is returned as it is.
pub fn display_name(id: &str) -> String {
    const ACRONYMS: [(&str, &str); 6] = [
        ("sac", "SAC"),
        ("qsac", "QSAC"),
        ("ik", "IK"),
        ("vqc", "VQC"),
        ("mlp", "MLP"),
        ("rl", "RL"),
    ];
    let is_acronym = |w: &str| ACRONYMS.iter().any(|(k, _)| *k == w);
    if id.contains(char::is_whitespace) || (!id.contains('_') && !is_acronym(id)) {
        return id.to_string();
    }
    let numbered = |w: &str, prefix: char| {
        w.strip_prefix(prefix)
            .filter(|n| !n.is_empty() && n.chars().all(|c| c.is_ascii_digit()))
            .map(str::to_string)
    };
    let mut words: Vec<String> = Vec::new();
    let mut tail: Vec<String> = Vec::new();
    for (i, w) in id.split('_').filter(|w| !w.is_empty()).enumerate() {
        // A seed or batch suffix reads as a clause ("QSAC actor, seed 0"), never a first word.
        if i > 0
            && let Some(n) = numbered(w, 's')
        {
            tail.push(format!("seed {n}"));
        } else if i > 0
            && let Some(n) = numbered(w, 'b')
        {
            tail.push(format!("batch {n}"));
        } else {
            let word = ACRONYMS
                .iter()
                .find(|(k, _)| *k == w)
                .map_or(w, |(_, v)| *v);
            words.push(word.to_string());
        }
    }
    std::iter::once(words.join(" "))
        .chain(tail)
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_names_read_as_words() {
        for (id, want) in [
            ("parameter_shift", "parameter shift"),
            ("qsac_actor_s0", "QSAC actor, seed 0"),
            ("full_qsac_s12", "full QSAC, seed 12"),
            ("full_qsac_b32", "full QSAC, batch 32"),
            ("sac_3k", "SAC 3k"),
            ("sac", "SAC"),
            ("adjoint", "adjoint"),
            ("deterministic benchmark", "deterministic benchmark"),
            // A leading "s1" is a word, not a seed.
            ("s1_run", "s1 run"),
        ] {
            assert_eq!(display_name(id), want, "{id}");
        }
    }
}
