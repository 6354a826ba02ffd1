//! Noisy circuits: a [`NoisyCircuit`] is a gate [`Circuit`] with [`ChannelOp`]s placed between
//! its gates, and a [`NoiseModel`] turns any circuit into one ("depolarizing after every
//! one-qubit gate, ..., a readout error on every qubit").
//!
//! The gates stay a plain [`Circuit`] (so parameter and input counts, shift rules and finite
//! differences are those of the gate circuit, and gate op `j` of the noisy circuit is op `j` of
//! [`NoisyCircuit::gates`]); each channel records how many gates precede it. Op indices in
//! errors count gates and channels together, in the order they were pushed (the order of a
//! circuit file's `ops` list).

use crate::ir::channel::{Channel, ChannelOp};
use crate::ir::circuit::{Angle, Circuit, Op};
use crate::ir::error::CircuitError;
use crate::ir::gate::Gate;
use serde::{Deserialize, Serialize};
use std::str::FromStr;
use thiserror::Error;

/// A gate circuit with channels between its gates.
#[derive(Clone, Debug, PartialEq)]
pub struct NoisyCircuit {
    gates: Circuit,
    /// `(number of gates before the channel, channel)`, in application order.
    channels: Vec<(usize, ChannelOp)>,
}

/// One step of a noisy circuit, in application order.
#[derive(Clone, Copy, Debug)]
pub enum Step<'a> {
    /// Gate op `index` of [`NoisyCircuit::gates`].
    Gate {
        /// Its position in the gate circuit's op list.
        index: usize,
        /// The gate op.
        op: &'a Op,
    },
    /// A channel, applied after the gates before it.
    Channel(&'a ChannelOp),
}

impl NoisyCircuit {
    /// A circuit without channels yet.
    pub fn new(gates: Circuit) -> Self {
        NoisyCircuit {
            gates,
            channels: Vec::new(),
        }
    }
    /// The gates alone, without the channels.
    pub fn gates(&self) -> &Circuit {
        &self.gates
    }
    /// The channels, each with the number of gates applied before it, in application order.
    pub fn channels(&self) -> &[(usize, ChannelOp)] {
        &self.channels
    }
    /// Whether any channel has been added.
    pub fn has_channels(&self) -> bool {
        !self.channels.is_empty()
    }
    /// Qubits of the register.
    pub fn n_qubits(&self) -> usize {
        self.gates.n_qubits()
    }
    /// Trainable parameters of the gate circuit.
    pub fn n_params(&self) -> usize {
        self.gates.n_params()
    }
    /// Input features per sample.
    pub fn n_inputs(&self) -> usize {
        self.gates.n_inputs()
    }
    /// Gates and channels together.
    pub fn n_ops(&self) -> usize {
        self.gates.ops().len() + self.channels.len()
    }
    /// Make `params` at least `n` long.
    pub fn reserve_params(&mut self, n: usize) {
        self.gates.reserve_params(n);
    }

    /// Append a gate (checked as [`Circuit::push`] does; the op index in an error counts
    /// channels too).
    pub fn push_gate(
        &mut self,
        gate: Gate,
        wires: &[usize],
        angles: &[Angle],
    ) -> Result<&mut Self, CircuitError> {
        let shift = self.channels.len();
        self.gates
            .push(gate, wires, angles)
            .map_err(|e| renumber(e, shift))?;
        Ok(self)
    }

    /// Append `channel(params)` on `wires` after every op so far.
    pub fn push_channel(
        &mut self,
        channel: Channel,
        wires: &[usize],
        params: &[f64],
    ) -> Result<&mut Self, CircuitError> {
        let op = self.n_ops();
        let n_qubits = self.n_qubits();
        if wires.len() != channel.arity() {
            return Err(CircuitError::ChannelWireCount {
                op,
                channel: channel.name(),
                expected: channel.arity(),
                got: wires.len(),
            });
        }
        for (i, &wire) in wires.iter().enumerate() {
            if wire >= n_qubits {
                return Err(CircuitError::WireOutOfRange { op, wire, n_qubits });
            }
            if wires[..i].contains(&wire) {
                return Err(CircuitError::DuplicateWire { op, wire });
            }
        }
        let c = ChannelOp::new(channel, wires, params)
            .map_err(|source| CircuitError::ChannelParam { op, source })?;
        self.channels.push((self.gates.ops().len(), c));
        Ok(self)
    }

    /// Gates and channels in application order.
    pub fn steps(&self) -> Vec<Step<'_>> {
        let mut out = Vec::with_capacity(self.n_ops());
        let mut next = self.channels.iter().peekable();
        for (index, op) in self.gates.ops().iter().enumerate() {
            while let Some((_, c)) = next.next_if(|(before, _)| *before == index) {
                out.push(Step::Channel(c));
            }
            out.push(Step::Gate { index, op });
        }
        out.extend(next.map(|(_, c)| Step::Channel(c)));
        out
    }
}

/// A gate's op index counts only gates; in a noisy circuit it counts the channels before it.
fn renumber(e: CircuitError, channels_before: usize) -> CircuitError {
    match e {
        CircuitError::WireOutOfRange { op, wire, n_qubits } => CircuitError::WireOutOfRange {
            op: op + channels_before,
            wire,
            n_qubits,
        },
        CircuitError::WrongWireCount {
            op,
            gate,
            expected,
            got,
        } => CircuitError::WrongWireCount {
            op: op + channels_before,
            gate,
            expected,
            got,
        },
        CircuitError::DuplicateWire { op, wire } => CircuitError::DuplicateWire {
            op: op + channels_before,
            wire,
        },
        CircuitError::WrongAngleCount {
            op,
            gate,
            expected,
            got,
        } => CircuitError::WrongAngleCount {
            op: op + channels_before,
            gate,
            expected,
            got,
        },
        CircuitError::NonFiniteAngle { op, slot, value } => CircuitError::NonFiniteAngle {
            op: op + channels_before,
            slot,
            value,
        },
        other => other,
    }
}

/// Noise applied to a whole circuit: after every gate, the channels below on the gate's
/// wires (a field at 0 adds nothing), and a readout error on every qubit at the end. The
/// serde form is a config's `[noise]` table; every field defaults to 0.
///
/// After a one-qubit gate: `depolarizing(depolarizing)`; after a two-qubit gate:
/// `depolarizing2(depolarizing2)` on its two wires; after every gate, on each of its wires:
/// `amplitude_damping(amplitude_damping)` then `phase_damping(phase_damping)`. At the end:
/// `readout_error(readout_p01, readout_p10)` on every qubit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseModel {
    /// Depolarizing probability `p` after each one-qubit gate, on its wire.
    #[serde(default)]
    pub depolarizing: f64,
    /// Two-qubit depolarizing probability `p` after each two-qubit gate, on its two wires.
    #[serde(default)]
    pub depolarizing2: f64,
    /// Amplitude-damping rate `γ` after every gate, on each of its wires.
    #[serde(default)]
    pub amplitude_damping: f64,
    /// Phase-damping rate `γ` after every gate, on each of its wires (after the amplitude damping).
    #[serde(default)]
    pub phase_damping: f64,
    /// Readout error at the end: the probability of reading 1 for a true 0.
    #[serde(default)]
    pub readout_p01: f64,
    /// Readout error at the end: the probability of reading 0 for a true 1.
    #[serde(default)]
    pub readout_p10: f64,
}

/// A bad noise model or `--noise` spec: names the field (or the text) at fault.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum NoiseError {
    /// A field is not finite or lies outside `[0, 1]`.
    #[error("noise: {field} = {value} is not a probability in [0, 1]")]
    NotAProbability {
        /// The field's name (`"depolarizing"`, `"readout_p01"`, ...).
        field: &'static str,
        /// The value found.
        value: f64,
    },
    #[error(
        "noise: unknown key `{key}` (use depolarizing, depolarizing2, amplitude_damping, phase_damping, readout, readout_p01, readout_p10)"
    )]
    /// A `--noise` key that names no field.
    UnknownKey {
        /// The key as written.
        key: String,
    },
    /// A `--noise` item without `=`.
    #[error("noise: `{item}` is not KEY=VALUE")]
    NotKeyValue {
        /// The comma-separated item as written.
        item: String,
    },
    /// A `--noise` value that does not parse as a number.
    #[error("noise: {key}: `{value}` is not a number")]
    NotANumber {
        /// The key as written.
        key: String,
        /// The text that should have been a number.
        value: String,
    },
}

impl NoiseModel {
    /// `(field name, value)` of every field, in declaration order.
    fn fields(&self) -> [(&'static str, f64); 6] {
        [
            ("depolarizing", self.depolarizing),
            ("depolarizing2", self.depolarizing2),
            ("amplitude_damping", self.amplitude_damping),
            ("phase_damping", self.phase_damping),
            ("readout_p01", self.readout_p01),
            ("readout_p10", self.readout_p10),
        ]
    }

    /// Every field a probability in `[0, 1]`.
    pub fn validate(&self) -> Result<(), NoiseError> {
        for (field, value) in self.fields() {
            if !(value.is_finite() && (0.0..=1.0).contains(&value)) {
                return Err(NoiseError::NotAProbability { field, value });
            }
        }
        Ok(())
    }

    /// Whether the model adds no channel at all.
    pub fn is_noiseless(&self) -> bool {
        self.fields().iter().all(|&(_, v)| v == 0.0)
    }

    /// `circuit` with this model's channels (validated first).
    pub fn apply(&self, circuit: &Circuit) -> Result<NoisyCircuit, NoiseError> {
        self.apply_noisy(&NoisyCircuit::new(circuit.clone()))
    }

    /// A noisy circuit with this model's channels added after each of its gates (its own
    /// channels stay where they are) and the readout errors at the end.
    pub fn apply_noisy(&self, circuit: &NoisyCircuit) -> Result<NoisyCircuit, NoiseError> {
        self.validate()?;
        let n_qubits = circuit.n_qubits();
        let mut noisy = NoisyCircuit::new(Circuit::new(n_qubits).expect("a valid register"));
        noisy.gates.reserve_params(circuit.n_params());
        noisy.gates.reserve_inputs(circuit.n_inputs());
        // Every push below is of a gate or channel already validated by `circuit`, or of a
        // channel with a validated probability on that gate's (distinct, in-range) wires:
        // none can fail.
        let ok = "validated above";
        for step in circuit.steps() {
            let op = match step {
                Step::Channel(c) => {
                    noisy
                        .push_channel(c.channel, &c.wires, &c.params)
                        .expect(ok);
                    continue;
                }
                Step::Gate { op, .. } => op,
            };
            noisy.push_gate(op.gate, &op.wires, &op.angles).expect(ok);
            match op.wires.len() {
                1 if self.depolarizing > 0.0 => {
                    noisy
                        .push_channel(Channel::Depolarizing, &op.wires, &[self.depolarizing])
                        .expect(ok);
                }
                2 if self.depolarizing2 > 0.0 => {
                    noisy
                        .push_channel(Channel::Depolarizing2, &op.wires, &[self.depolarizing2])
                        .expect(ok);
                }
                _ => {}
            }
            for &w in &op.wires {
                if self.amplitude_damping > 0.0 {
                    noisy
                        .push_channel(Channel::AmplitudeDamping, &[w], &[self.amplitude_damping])
                        .expect(ok);
                }
                if self.phase_damping > 0.0 {
                    noisy
                        .push_channel(Channel::PhaseDamping, &[w], &[self.phase_damping])
                        .expect(ok);
                }
            }
        }
        if self.readout_p01 > 0.0 || self.readout_p10 > 0.0 {
            for q in 0..circuit.n_qubits() {
                noisy
                    .push_channel(
                        Channel::ReadoutError,
                        &[q],
                        &[self.readout_p01, self.readout_p10],
                    )
                    .expect(ok);
            }
        }
        Ok(noisy)
    }
}

/// `depolarizing=0.01,depolarizing2=0.02,readout=0.02` (the CLI's `--noise`): comma-separated
/// `KEY=VALUE` with the field names of [`NoiseModel`], and `readout` for both readout fields.
impl FromStr for NoiseModel {
    type Err = NoiseError;
    fn from_str(text: &str) -> Result<Self, NoiseError> {
        let mut m = NoiseModel::default();
        for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (key, value) = item
                .split_once('=')
                .ok_or_else(|| NoiseError::NotKeyValue { item: item.into() })?;
            let (key, value) = (key.trim(), value.trim());
            let v: f64 = value.parse().map_err(|_| NoiseError::NotANumber {
                key: key.into(),
                value: value.into(),
            })?;
            match key {
                "depolarizing" => m.depolarizing = v,
                "depolarizing2" => m.depolarizing2 = v,
                "amplitude_damping" => m.amplitude_damping = v,
                "phase_damping" => m.phase_damping = v,
                "readout" => (m.readout_p01, m.readout_p10) = (v, v),
                "readout_p01" => m.readout_p01 = v,
                "readout_p10" => m.readout_p10 = v,
                _ => return Err(NoiseError::UnknownKey { key: key.into() }),
            }
        }
        m.validate()?;
        Ok(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ir::templates;

    #[test]
    fn a_model_puts_channels_after_each_gate_and_readout_at_the_end() {
        let mut c = Circuit::new(2).unwrap();
        c.fixed(Gate::H, &[0]).unwrap();
        c.fixed(Gate::Cx, &[0, 1]).unwrap();
        let m = NoiseModel {
            depolarizing: 0.01,
            depolarizing2: 0.02,
            amplitude_damping: 0.03,
            readout_p01: 0.04,
            ..NoiseModel::default()
        };
        let noisy = m.apply(&c).unwrap();
        let names: Vec<String> = noisy
            .steps()
            .iter()
            .map(|s| match s {
                Step::Gate { op, .. } => op.gate.name().to_string(),
                Step::Channel(c) => format!("{}{:?}", c.channel.name(), c.wires),
            })
            .collect();
        assert_eq!(
            names,
            [
                "h",
                "depolarizing[0]",
                "amplitude_damping[0]",
                "cx",
                "depolarizing2[0, 1]",
                "amplitude_damping[0]",
                "amplitude_damping[1]",
                "readout_error[0]",
                "readout_error[1]"
            ]
        );
        assert_eq!(noisy.gates(), &c);
        let r = templates::reuploading(3, 2);
        assert_eq!(NoiseModel::default().apply(&r).unwrap().channels().len(), 0);
        assert_eq!(NoiseModel::default().apply(&r).unwrap().gates(), &r);
    }

    #[test]
    fn noise_specs_parse_with_errors_naming_the_culprit() {
        let m: NoiseModel = "depolarizing=0.01, depolarizing2=0.02,readout=0.03"
            .parse()
            .unwrap();
        assert_eq!(
            m,
            NoiseModel {
                depolarizing: 0.01,
                depolarizing2: 0.02,
                readout_p01: 0.03,
                readout_p10: 0.03,
                ..NoiseModel::default()
            }
        );
        let e = |s: &str| s.parse::<NoiseModel>().unwrap_err().to_string();
        assert!(e("depolarising=0.1").contains("unknown key `depolarising`"));
        assert!(e("depolarizing").contains("`depolarizing` is not KEY=VALUE"));
        assert!(e("depolarizing=abc").contains("depolarizing: `abc` is not a number"));
        assert_eq!(
            e("readout_p10=1.5"),
            "noise: readout_p10 = 1.5 is not a probability in [0, 1]"
        );
        assert!(e("depolarizing=NaN").contains("not a probability"));
    }

    #[test]
    fn channel_errors_name_the_op() {
        let mut n = NoisyCircuit::new(Circuit::new(2).unwrap());
        n.push_gate(Gate::H, &[0], &[]).unwrap();
        let e = n
            .push_channel(Channel::BitFlip, &[0], &[1.2])
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "op 1: channel bit_flip: p = 1.2 is not a probability in [0, 1]"
        );
        n.push_channel(Channel::BitFlip, &[0], &[0.2]).unwrap();
        assert!(matches!(
            n.push_channel(Channel::Depolarizing2, &[0], &[0.1]),
            Err(CircuitError::ChannelWireCount { op: 2, .. })
        ));
        assert!(matches!(
            n.push_channel(Channel::Depolarizing2, &[1, 1], &[0.1]),
            Err(CircuitError::DuplicateWire { op: 2, wire: 1 })
        ));
        // A gate after one channel is op 2, not gate 1.
        assert!(matches!(
            n.push_gate(Gate::H, &[5], &[]),
            Err(CircuitError::WireOutOfRange { op: 2, .. })
        ));
    }
}
