//! Bounds on sizes given on the command line, checked before anything is allocated: shots
//! against [`MAX_SHOTS`], and a simulated state's bytes against the memory this machine has
//! available (`MemAvailable` of `/proc/meminfo`, read here at the edge, never in a library).

use anyhow::bail;

use crate::input::human_bytes;
use crate::models::{MAX_SHOTS, MAX_TRAJECTORIES};

/// The memory assumed available where `/proc/meminfo` cannot be read: 8 GiB.
pub const FALLBACK_MEMORY: u64 = 8 << 30;

/// Refuses `flag`'s `shots` above [`MAX_SHOTS`] (0 is the caller's to judge).
pub fn check_shots(flag: &str, shots: usize) -> anyhow::Result<()> {
    if shots > MAX_SHOTS {
        bail!(
            "{flag} {shots} is more than the limit {MAX_SHOTS} (2^27; each shot's outcome is held \
             until counted, 8 bytes a shot)"
        );
    }
    Ok(())
}

/// Refuses `flag`'s `trajectories` above [`MAX_TRAJECTORIES`] (0 is the caller's to judge).
pub fn check_trajectories(flag: &str, trajectories: usize) -> anyhow::Result<()> {
    if trajectories > MAX_TRAJECTORIES {
        bail!(
            "{flag} {trajectories} is more than the limit {MAX_TRAJECTORIES} (2^24; each is a \
             whole statevector simulation)"
        );
    }
    Ok(())
}

/// The bytes of memory available and where that number comes from.
pub fn available_memory() -> (u64, &'static str) {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| mem_available(&t))
        .map_or(
            (
                FALLBACK_MEMORY,
                "the fixed cap (/proc/meminfo has no MemAvailable)",
            ),
            |b| (b, "MemAvailable in /proc/meminfo"),
        )
}

/// `MemAvailable` of `/proc/meminfo`'s text, in bytes.
fn mem_available(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kib.checked_mul(1024)
}

/// Refuses to simulate `n_qubits` qubits when the state (a statevector, or a density matrix
/// when `density`) and the working copies an evaluation holds (`copies`, counted with it) need
/// more bytes than `available`. Amplitudes are complex `f64`, 16 bytes.
pub fn check_state_memory(
    n_qubits: usize,
    density: bool,
    copies: u32,
    (available, source): (u64, &str),
) -> anyhow::Result<()> {
    let exponent = if density { 2 * n_qubits } else { n_qubits };
    let state = 1u128
        .checked_shl(exponent as u32)
        .map_or(u128::MAX, |dim| dim.saturating_mul(16));
    let total = state.saturating_mul(copies as u128);
    if total > available as u128 {
        bail!(
            "a {n_qubits}-qubit {} is {} (complex f64) and the evaluation holds about {copies} \
             of them, {}: more than the limit of {} available ({source})",
            if density {
                "density matrix"
            } else {
                "statevector"
            },
            human_bytes(state),
            human_bytes(total),
            human_bytes(available as u128),
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shots_above_the_limit_are_named() {
        check_shots("--shots", MAX_SHOTS).unwrap();
        check_trajectories("--trajectories", MAX_TRAJECTORIES).unwrap();
        let e = check_trajectories("--trajectories", usize::MAX)
            .unwrap_err()
            .to_string();
        assert!(e.contains("--trajectories 18446744073709551615") && e.contains("16777216"));
        let e = check_shots("--shots", usize::MAX).unwrap_err().to_string();
        assert!(
            e.contains("--shots 18446744073709551615") && e.contains("134217728"),
            "{e}"
        );
    }

    #[test]
    fn memory_is_read_from_meminfo_and_states_are_checked_against_it() {
        let text = "MemTotal:       32000000 kB\nMemAvailable:   2097152 kB\n";
        assert_eq!(mem_available(text), Some(2 << 30));
        assert_eq!(mem_available("MemTotal: 1 kB\n"), None);
        let (bytes, _) = available_memory();
        assert!(bytes > 0);
        // 2 GiB available: 26 qubits (1 GiB state) x 3 copies does not fit, 24 qubits does.
        let limit = (2u64 << 30, "test");
        let e = check_state_memory(26, false, 3, limit)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("26-qubit statevector is 1.0 GiB")
                && e.contains("3.0 GiB")
                && e.contains("limit of 2.0 GiB"),
            "{e}"
        );
        check_state_memory(24, false, 3, limit).unwrap();
        let e = check_state_memory(30, false, 3, (FALLBACK_MEMORY, "x"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("16.0 GiB") && e.contains("8.0 GiB"), "{e}");
        // A density matrix squares the dimension.
        assert!(check_state_memory(12, true, 3, limit).is_ok());
        assert!(check_state_memory(13, true, 3, limit).is_err());
        assert_eq!(human_bytes(512), "512 B");
    }
}
