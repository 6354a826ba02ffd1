//! The circuit file format the CLI reads, and its validation errors (each names the field):
//!
//! ```json
//! {"qubits": 3, "params": [0.1, 0.2],
//!  "ops": [{"gate": "h", "wires": [0]}, {"gate": "rx", "wires": [1], "param": 0},
//!          {"gate": "crz", "wires": [0, 2], "param": 1},
//!          {"gate": "u3", "wires": [2], "param": [0, 1, 0]},
//!          {"gate": "rz", "wires": [2], "angle": 0.25}],
//!  "observable": [{"coeff": 1.0, "paulis": "Z", "wires": [0]},
//!                 {"coeff": -0.5, "paulis": "ZX", "wires": [0, 2]}]}
//! ```
//!
//! `param` is an index into `params` (a list for multi-angle gates; a parameter may be used
//! by several ops), `angle` a constant (a list for multi-angle gates); `observable` is
//! optional.
//!
//! Noise channels go in the same `ops` list, named by `channel` with their parameters as
//! fields (the names in [`crate::ir::channel`]'s table): `{"channel": "depolarizing", "wires": [0],
//! "p": 0.01}`, `{"channel": "amplitude_damping", "wires": [1], "gamma": 0.05}`,
//! `{"channel": "readout_error", "wires": [0], "p01": 0.02, "p10": 0.03}`. Every channel
//! parameter must be a probability in `[0, 1]`. [`parse_noisy`] reads files with channels
//! (into a [`NoisyCircuit`]); [`parse`] reads gate-only files and names the first channel of a
//! noisy one as an error. Unknown fields are rejected (a typo must not silently drop an angle). JSON cannot
//! spell NaN or infinity; numbers beyond the f64 range are reported as non-finite with the
//! field that holds them.

use crate::ir::channel::Channel;
use crate::ir::circuit::{Angle, Circuit};
use crate::ir::error::CircuitError;
use crate::ir::gate::Gate;
use crate::ir::noise::NoisyCircuit;
use crate::ir::observable::Observable;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};
use std::fmt;
use thiserror::Error;

/// A circuit with bound parameter values and an optional observable.
#[derive(Clone, Debug, PartialEq)]
pub struct CircuitFile {
    /// The gate circuit the file describes.
    pub circuit: Circuit,
    /// The file's `params` values, indexed by the ops' `param` entries (radians).
    pub params: Vec<f64>,
    /// The file's `observable`, if it gives one.
    pub observable: Option<Observable>,
}

/// A circuit file that may hold channels: a [`NoisyCircuit`] with bound parameter values and
/// an optional observable.
#[derive(Clone, Debug, PartialEq)]
pub struct NoisyCircuitFile {
    /// The gates and channels the file describes, in file order.
    pub circuit: NoisyCircuit,
    /// The file's `params` values, indexed by the ops' `param` entries (radians).
    pub params: Vec<f64>,
    /// The file's `observable`, if it gives one.
    pub observable: Option<Observable>,
}

/// What is wrong with a circuit file, and where (`field` is a path such as `ops[3].wires`).
#[derive(Debug, Error, Clone, PartialEq)]
pub enum JsonError {
    /// The text is not JSON, or not of the file's shape (serde's message).
    #[error("invalid circuit file: {message}")]
    Syntax {
        /// serde_json's description, with line and column.
        message: String,
    },
    /// A `gate` names no gate of the set.
    #[error("{field}: unknown gate `{name}`")]
    UnknownGate {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
        /// The name as written.
        name: String,
    },
    /// A wire is at or past `qubits`.
    #[error("{field}: wire {wire} out of range for {n_qubits} qubits")]
    WireOutOfRange {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
        /// The offending wire.
        wire: usize,
        /// The file's `qubits`.
        n_qubits: usize,
    },
    /// A gate was given a different number of wires than it acts on.
    #[error("{field}: gate {gate} acts on {expected} wire(s), got {got}")]
    WrongWireCount {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
        /// The gate's name.
        gate: String,
        /// Wires the gate acts on.
        expected: usize,
        /// Wires listed.
        got: usize,
    },
    /// An op lists the same wire twice.
    #[error("{field}: wire {wire} used twice")]
    DuplicateWire {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
        /// The repeated wire.
        wire: usize,
    },
    /// A `param` index is at or past the length of `params`.
    #[error("{field}: parameter index {index} out of range ({n_params} params given)")]
    ParamOutOfRange {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
        /// The index given.
        index: usize,
        /// The length of the file's `params`.
        n_params: usize,
    },
    /// A gate was given a different number of angles than it takes.
    #[error("{field}: gate {gate} takes {expected} angle(s), got {got}")]
    WrongAngleCount {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
        /// The gate's name.
        gate: String,
        /// Angles the gate takes.
        expected: usize,
        /// Angles given.
        got: usize,
    },
    /// A gate with angles has neither `param` nor `angle`.
    #[error(
        "{field}: gate {gate} takes {expected} angle(s): give `param` (indices) or `angle` (values)"
    )]
    MissingAngle {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
        /// The gate's name.
        gate: String,
        /// Angles the gate takes.
        expected: usize,
    },
    /// An op gives both `param` and `angle`.
    #[error("{field}: give either `param` or `angle`, not both")]
    ParamAndAngle {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
    },
    /// A number (angle, parameter, coefficient) is NaN or infinite.
    #[error("{field}: not a finite number")]
    NonFinite {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
    },
    /// A value the format forbids, with the reason (e.g. `qubits` of 0).
    #[error("{field}: {problem}")]
    Invalid {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A `channel` names no channel of the set.
    #[error("{field}: unknown channel `{name}`")]
    UnknownChannel {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
        /// The name as written.
        name: String,
    },
    /// A channel op lacks one of its channel's parameters.
    #[error("{field}: channel {channel} needs `{param}`")]
    MissingChannelParam {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
        /// The channel's name.
        channel: String,
        /// The missing parameter's key (`"p"`, `"gamma"`, ...).
        param: String,
    },
    /// A channel op has a key its channel does not take.
    #[error("{field}: channel {channel} does not take `{param}` (it takes {takes})")]
    UnexpectedChannelParam {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
        /// The channel's name.
        channel: String,
        /// The unexpected key.
        param: String,
        /// The keys the channel takes, listed for the message.
        takes: String,
    },
    /// A channel parameter is outside `[0, 1]`.
    #[error("{field}: {value} is not a probability in [0, 1]")]
    NotAProbability {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
        /// The value found.
        value: f64,
    },
    /// A channel was given a different number of wires than it acts on.
    #[error("{field}: channel {channel} acts on {expected} wire(s), got {got}")]
    ChannelWireCount {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
        /// The channel's name.
        channel: String,
        /// Wires the channel acts on.
        expected: usize,
        /// Wires listed.
        got: usize,
    },
    /// An op has neither `gate` nor `channel`.
    #[error("{field}: give `gate` or `channel`")]
    NoGateOrChannel {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
    },
    /// An op has both `gate` and `channel`.
    #[error("{field}: give `gate` or `channel`, not both")]
    GateAndChannel {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
    },
    /// The gate-only reader met a noise channel (read the file with `parse_noisy`).
    #[error(
        "{field}: this file has noise channels; evaluate it with the density-matrix backend (json::parse_noisy)"
    )]
    HasChannels {
        /// Path of the field at fault (`ops[3].wires`).
        field: String,
    },
}

#[derive(Deserialize)]
#[serde(untagged)]
enum OneOrMany<T> {
    One(T),
    Many(Vec<T>),
}

impl<T: Clone> OneOrMany<T> {
    fn to_vec(&self) -> Vec<T> {
        match self {
            OneOrMany::One(x) => vec![x.clone()],
            OneOrMany::Many(v) => v.clone(),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOp {
    #[serde(default)]
    gate: Option<String>,
    #[serde(default)]
    channel: Option<String>,
    wires: Vec<usize>,
    // The channel parameters: every name in the channel table's `params` column.
    #[serde(default)]
    p: Option<f64>,
    #[serde(default)]
    gamma: Option<f64>,
    #[serde(default)]
    p01: Option<f64>,
    #[serde(default)]
    p10: Option<f64>,
    #[serde(default)]
    param: Option<OneOrMany<usize>>,
    #[serde(default, deserialize_with = "de_angle")]
    angle: Option<OneOrMany<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTerm {
    coeff: f64,
    paulis: String,
    wires: Vec<usize>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    qubits: usize,
    #[serde(default, deserialize_with = "de_params")]
    params: Vec<f64>,
    #[serde(deserialize_with = "de_ops")]
    ops: Vec<RawOp>,
    #[serde(default)]
    observable: Option<Vec<RawTerm>>,
}

/// serde_json's message without its trailing position (the outer error adds one), with its
/// out-of-range wording replaced by ours.
fn inner_message(e: impl fmt::Display) -> String {
    let s = e.to_string();
    let s = s.split(" at line ").next().unwrap_or(&s).to_string();
    if s.contains("number out of range") {
        "not a finite number (out of the f64 range)".into()
    } else {
        s
    }
}

fn de_angle<'de, D: Deserializer<'de>>(d: D) -> Result<Option<OneOrMany<f64>>, D::Error> {
    Option::<OneOrMany<f64>>::deserialize(d)
        .map_err(|e| de::Error::custom(format!("angle: {}", inner_message(e))))
}

fn de_params<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    struct V;
    impl<'de> Visitor<'de> for V {
        type Value = Vec<f64>;
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a list of numbers")
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<f64>, A::Error> {
            let mut out = Vec::new();
            loop {
                let i = out.len();
                match seq.next_element::<f64>() {
                    Ok(Some(v)) => out.push(v),
                    Ok(None) => return Ok(out),
                    Err(e) => {
                        return Err(de::Error::custom(format!(
                            "params[{i}]: {}",
                            inner_message(e)
                        )));
                    }
                }
            }
        }
    }
    d.deserialize_seq(V)
}

fn de_ops<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<RawOp>, D::Error> {
    struct V;
    impl<'de> Visitor<'de> for V {
        type Value = Vec<RawOp>;
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a list of ops")
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<RawOp>, A::Error> {
            let mut out = Vec::new();
            loop {
                let i = out.len();
                match seq.next_element::<RawOp>() {
                    Ok(Some(v)) => out.push(v),
                    Ok(None) => return Ok(out),
                    Err(e) => {
                        return Err(de::Error::custom(format!("ops[{i}]: {}", inner_message(e))));
                    }
                }
            }
        }
    }
    d.deserialize_seq(V)
}

/// Parse and validate a circuit file without channels (a file with channels is an error
/// naming its first channel; read it with [`parse_noisy`]).
pub fn parse(text: &str) -> Result<CircuitFile, JsonError> {
    let f = parse_noisy(text)?;
    if let Some((gates_before, _)) = f.circuit.channels().first() {
        return Err(JsonError::HasChannels {
            field: format!("ops[{gates_before}].channel"),
        });
    }
    Ok(CircuitFile {
        circuit: f.circuit.gates().clone(),
        params: f.params,
        observable: f.observable,
    })
}

impl RawOp {
    /// The value of the channel parameter field `name`.
    fn channel_param(&self, name: &str) -> Option<f64> {
        match name {
            "p" => self.p,
            "gamma" => self.gamma,
            "p01" => self.p01,
            "p10" => self.p10,
            _ => unreachable!("every name of the channel table has a field in RawOp"),
        }
    }

    /// The channel parameter fields that are set, by name.
    fn channel_params_given(&self) -> Vec<&'static str> {
        [
            ("p", self.p),
            ("gamma", self.gamma),
            ("p01", self.p01),
            ("p10", self.p10),
        ]
        .into_iter()
        .filter(|(_, v)| v.is_some())
        .map(|(k, _)| k)
        .collect()
    }
}

/// Check and push channel op `i`.
fn push_channel(
    circuit: &mut NoisyCircuit,
    i: usize,
    op: &RawOp,
    name: &str,
) -> Result<(), JsonError> {
    let field = |f: &str| format!("ops[{i}].{f}");
    let channel = Channel::from_name(&name.to_ascii_lowercase()).ok_or_else(|| {
        JsonError::UnknownChannel {
            field: field("channel"),
            name: name.into(),
        }
    })?;
    let takes = channel.param_names();
    if op.param.is_some() || op.angle.is_some() {
        let param = if op.param.is_some() { "param" } else { "angle" };
        return Err(JsonError::UnexpectedChannelParam {
            field: field(param),
            channel: channel.name().into(),
            param: param.into(),
            takes: takes.join(", "),
        });
    }
    if let Some(extra) = op
        .channel_params_given()
        .into_iter()
        .find(|g| !takes.contains(g))
    {
        return Err(JsonError::UnexpectedChannelParam {
            field: field(extra),
            channel: channel.name().into(),
            param: extra.into(),
            takes: takes.join(", "),
        });
    }
    let mut params = Vec::with_capacity(takes.len());
    for &name in takes {
        let v = op
            .channel_param(name)
            .ok_or_else(|| JsonError::MissingChannelParam {
                field: format!("ops[{i}]"),
                channel: channel.name().into(),
                param: name.into(),
            })?;
        if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
            return Err(JsonError::NotAProbability {
                field: field(name),
                value: v,
            });
        }
        params.push(v);
    }
    let n = circuit.n_qubits();
    if op.wires.len() != channel.arity() {
        return Err(JsonError::ChannelWireCount {
            field: field("wires"),
            channel: channel.name().into(),
            expected: channel.arity(),
            got: op.wires.len(),
        });
    }
    check_wires(i, &op.wires, n)?;
    circuit
        .push_channel(channel, &op.wires, &params)
        .map_err(|e| JsonError::Invalid {
            field: format!("ops[{i}]"),
            problem: e.to_string(),
        })?;
    Ok(())
}

/// Parse and validate a circuit file that may hold noise channels.
pub fn parse_noisy(text: &str) -> Result<NoisyCircuitFile, JsonError> {
    let raw: RawFile = serde_json::from_str(text).map_err(|e| JsonError::Syntax {
        message: e.to_string(),
    })?;
    let n = raw.qubits;
    let mut circuit = NoisyCircuit::new(Circuit::new(n).map_err(|e| JsonError::Invalid {
        field: "qubits".into(),
        problem: e.to_string(),
    })?);
    for (i, v) in raw.params.iter().enumerate() {
        if !v.is_finite() {
            return Err(JsonError::NonFinite {
                field: format!("params[{i}]"),
            });
        }
    }
    let np = raw.params.len();
    circuit.reserve_params(np);
    for (i, op) in raw.ops.iter().enumerate() {
        let field = |f: &str| format!("ops[{i}].{f}");
        let gate_name = match (&op.gate, &op.channel) {
            (Some(_), Some(_)) => {
                return Err(JsonError::GateAndChannel {
                    field: format!("ops[{i}]"),
                });
            }
            (None, None) => {
                return Err(JsonError::NoGateOrChannel {
                    field: format!("ops[{i}]"),
                });
            }
            (None, Some(name)) => {
                push_channel(&mut circuit, i, op, name)?;
                continue;
            }
            (Some(name), None) => name,
        };
        if let Some(extra) = op.channel_params_given().first() {
            return Err(JsonError::Invalid {
                field: field(extra),
                problem: format!(
                    "`{extra}` is a channel parameter; a gate takes `param` or `angle`"
                ),
            });
        }
        let gate = Gate::from_name(&gate_name.to_ascii_lowercase()).ok_or_else(|| {
            JsonError::UnknownGate {
                field: field("gate"),
                name: gate_name.clone(),
            }
        })?;
        if op.wires.len() != gate.arity() {
            return Err(JsonError::WrongWireCount {
                field: field("wires"),
                gate: gate.name().into(),
                expected: gate.arity(),
                got: op.wires.len(),
            });
        }
        check_wires(i, &op.wires, n)?;
        let na = gate.n_angles();
        let angles: Vec<Angle> = match (&op.param, &op.angle) {
            (Some(_), Some(_)) => {
                return Err(JsonError::ParamAndAngle {
                    field: format!("ops[{i}]"),
                });
            }
            (None, None) if na == 0 => vec![],
            (None, None) => {
                return Err(JsonError::MissingAngle {
                    field: format!("ops[{i}]"),
                    gate: gate.name().into(),
                    expected: na,
                });
            }
            (Some(p), None) => {
                let idx = p.to_vec();
                if let Some((j, &k)) = idx.iter().enumerate().find(|(_, k)| **k >= np) {
                    let f = if matches!(p, OneOrMany::One(_)) {
                        field("param")
                    } else {
                        format!("ops[{i}].param[{j}]")
                    };
                    return Err(JsonError::ParamOutOfRange {
                        field: f,
                        index: k,
                        n_params: np,
                    });
                }
                idx.into_iter().map(Angle::Param).collect()
            }
            (None, Some(a)) => {
                let v = a.to_vec();
                if let Some(j) = v.iter().position(|x| !x.is_finite()) {
                    return Err(JsonError::NonFinite {
                        field: format!("ops[{i}].angle[{j}]"),
                    });
                }
                v.into_iter().map(Angle::Const).collect()
            }
        };
        if angles.len() != na {
            let f = if op.param.is_some() {
                field("param")
            } else {
                field("angle")
            };
            return Err(JsonError::WrongAngleCount {
                field: f,
                gate: gate.name().into(),
                expected: na,
                got: angles.len(),
            });
        }
        circuit
            .push_gate(gate, &op.wires, &angles)
            .map_err(|e| JsonError::Invalid {
                field: format!("ops[{i}]"),
                problem: e.to_string(),
            })?;
    }
    let observable = match raw.observable {
        None => None,
        Some(terms) => {
            let mut obs = Observable::empty();
            for (t, term) in terms.iter().enumerate() {
                let field = format!("observable[{t}]");
                if !term.coeff.is_finite() {
                    return Err(JsonError::NonFinite {
                        field: format!("{field}.coeff"),
                    });
                }
                obs.add_term(term.coeff, &term.paulis, &term.wires)
                    .map_err(|e| observable_error(&field, e, n))?;
            }
            obs.validate(n)
                .map_err(|e| observable_error("observable", e, n))?;
            Some(obs)
        }
    };
    Ok(NoisyCircuitFile {
        circuit,
        params: raw.params,
        observable,
    })
}

fn observable_error(field: &str, e: CircuitError, n_qubits: usize) -> JsonError {
    match e {
        CircuitError::ObservableWire { term, wire, .. } => JsonError::WireOutOfRange {
            field: format!("observable[{term}].wires"),
            wire,
            n_qubits,
        },
        CircuitError::BadPauli { .. } | CircuitError::PauliWireCount { .. } => JsonError::Invalid {
            field: format!("{field}.paulis"),
            problem: e.to_string(),
        },
        other => JsonError::Invalid {
            field: field.into(),
            problem: other.to_string(),
        },
    }
}

#[derive(Serialize)]
struct OutOp {
    gate: &'static str,
    wires: Vec<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    param: Option<serde_json::Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    angle: Option<serde_json::Value>,
}

#[derive(Serialize)]
struct OutTerm {
    coeff: f64,
    paulis: String,
    wires: Vec<usize>,
}

/// Write a circuit file. Ops that mix parameters and constants, or use input features, have
/// no spelling in this format: they are bound to values (inputs must then be bound first).
pub fn to_json(f: &CircuitFile) -> Result<String, JsonError> {
    let mut ops = Vec::new();
    for (i, op) in f.circuit.ops().iter().enumerate() {
        let all_params: Option<Vec<usize>> = op
            .angles
            .iter()
            .map(|a| {
                if let Angle::Param(k) = a {
                    Some(*k)
                } else {
                    None
                }
            })
            .collect();
        let all_const: Option<Vec<f64>> = op
            .angles
            .iter()
            .map(|a| {
                if let Angle::Const(v) = a {
                    Some(*v)
                } else {
                    None
                }
            })
            .collect();
        let one = op.angles.len() == 1;
        let (param, angle) = if op.angles.is_empty() {
            (None, None)
        } else if let Some(p) = all_params {
            (Some(if one { p[0].into() } else { p.into() }), None)
        } else if let Some(v) = all_const {
            (None, Some(if one { v[0].into() } else { v.into() }))
        } else {
            let mut v = Vec::new();
            for a in &op.angles {
                v.push(match *a {
                    Angle::Const(x) => x,
                    Angle::Param(k) => f.params[k],
                    Angle::Input(_) => {
                        return Err(JsonError::Invalid {
                            field: format!("ops[{i}]"),
                            problem: "input-feature angles cannot be written to a circuit file"
                                .into(),
                        });
                    }
                });
            }
            (None, Some(serde_json::Value::from(v)))
        };
        ops.push(OutOp {
            gate: op.gate.name(),
            wires: op.wires.clone(),
            param,
            angle,
        });
    }
    let observable = f.observable.as_ref().map(|o| {
        o.terms
            .iter()
            .map(|t| OutTerm {
                coeff: t.coeff,
                paulis: t.paulis.iter().map(|(p, _)| p.to_char()).collect(),
                wires: t.paulis.iter().map(|(_, w)| *w).collect(),
            })
            .collect::<Vec<_>>()
    });
    let v = serde_json::json!({
        "qubits": f.circuit.n_qubits(),
        "params": f.params,
        "ops": ops,
        "observable": observable,
    });
    let mut v = v;
    if f.observable.is_none() {
        v.as_object_mut().map(|m| m.remove("observable"));
    }
    Ok(serde_json::to_string(&v).expect("serialisable"))
}

/// Op `i`'s wires: each below `n` and none twice.
fn check_wires(i: usize, wires: &[usize], n: usize) -> Result<(), JsonError> {
    for (j, &w) in wires.iter().enumerate() {
        if w >= n {
            return Err(JsonError::WireOutOfRange {
                field: format!("ops[{i}].wires[{j}]"),
                wire: w,
                n_qubits: n,
            });
        }
        if wires[..j].contains(&w) {
            return Err(JsonError::DuplicateWire {
                field: format!("ops[{i}].wires"),
                wire: w,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{"qubits": 3, "params": [0.1, 0.2], "ops": [{"gate": "h", "wires": [0]},
        {"gate": "rx", "wires": [1], "param": 0}, {"gate": "crz", "wires": [0, 2], "param": 1},
        {"gate": "u3", "wires": [2], "param": [0, 1, 0]}, {"gate": "rz", "wires": [2], "angle": 0.25}],
        "observable": [{"coeff": 1.0, "paulis": "Z", "wires": [0]}, {"coeff": -0.5, "paulis": "ZX", "wires": [0, 2]}]}"#;

    #[test]
    fn parses_the_issue_example_and_round_trips() {
        let f = parse(GOOD).unwrap();
        assert_eq!(f.circuit.ops().len(), 5);
        assert_eq!(
            f.circuit.ops()[3].angles,
            vec![Angle::Param(0), Angle::Param(1), Angle::Param(0)]
        );
        assert_eq!(f.observable.as_ref().unwrap().terms.len(), 2);
        let back = parse(&to_json(&f).unwrap()).unwrap();
        assert_eq!(back, f);
    }

    fn err(text: &str) -> String {
        parse(text).unwrap_err().to_string()
    }

    #[test]
    fn errors_name_the_field() {
        let e = err(
            r#"{"qubits": 2, "ops": [{"gate": "h", "wires": [0]}, {"gate": "foo", "wires": [0]}]}"#,
        );
        assert_eq!(e, "ops[1].gate: unknown gate `foo`");
        let e = err(r#"{"qubits": 2, "ops": [{"gate": "h", "wires": [2]}]}"#);
        assert_eq!(e, "ops[0].wires[0]: wire 2 out of range for 2 qubits");
        let e = err(r#"{"qubits": 2, "ops": [{"gate": "cx", "wires": [0]}]}"#);
        assert_eq!(e, "ops[0].wires: gate cx acts on 2 wire(s), got 1");
        let e = err(
            r#"{"qubits": 2, "params": [0.5], "ops": [{"gate": "rx", "wires": [0], "param": 1}]}"#,
        );
        assert_eq!(
            e,
            "ops[0].param: parameter index 1 out of range (1 params given)"
        );
        let e = err(
            r#"{"qubits": 2, "params": [0.5], "ops": [{"gate": "u3", "wires": [0], "param": [0, 0, 3]}]}"#,
        );
        assert_eq!(
            e,
            "ops[0].param[2]: parameter index 3 out of range (1 params given)"
        );
        let e = err(r#"{"qubits": 2, "params": [0.5, 1e999], "ops": []}"#);
        assert!(e.contains("params[1]: not a finite number"), "{e}");
        let e = err(r#"{"qubits": 2, "ops": [{"gate": "rx", "wires": [0], "angle": -1e400}]}"#);
        assert!(e.contains("ops[0]: angle: not a finite number"), "{e}");
        let e = err(r#"{"qubits": 2, "ops": [{"gate": "rx", "wires": [0]}]}"#);
        assert!(e.starts_with("ops[0]: gate rx takes 1 angle(s)"), "{e}");
        let e = err(r#"{"qubits": 2, "ops": [{"gate": "rx", "wires": [0], "parm": 0}]}"#);
        assert!(e.contains("ops[0]: unknown field `parm`"), "{e}");
        let e = err(
            r#"{"qubits": 2, "ops": [], "observable": [{"coeff": 1, "paulis": "Z", "wires": [5]}]}"#,
        );
        assert_eq!(e, "observable[0].wires: wire 5 out of range for 2 qubits");
        let e = err(
            r#"{"qubits": 2, "ops": [], "observable": [{"coeff": 1, "paulis": "Q", "wires": [0]}]}"#,
        );
        assert!(e.starts_with("observable[0].paulis"), "{e}");
        let e = err(r#"{"qubits": 0, "ops": []}"#);
        assert!(e.starts_with("qubits:"), "{e}");
        let e = err(r#"{"qubits": 2}"#);
        assert!(e.contains("missing field `ops`"), "{e}");
    }

    const NOISY: &str = r#"{"qubits": 2, "params": [0.3], "ops": [
        {"gate": "rx", "wires": [0], "param": 0},
        {"channel": "depolarizing", "wires": [0], "p": 0.01},
        {"gate": "cx", "wires": [0, 1]},
        {"channel": "depolarizing2", "wires": [0, 1], "p": 0.02},
        {"channel": "amplitude_damping", "wires": [1], "gamma": 0.05},
        {"channel": "Readout_Error", "wires": [0], "p01": 0.02, "p10": 0.03}]}"#;

    #[test]
    fn channels_sit_in_the_ops_list() {
        let f = parse_noisy(NOISY).unwrap();
        let c = &f.circuit;
        assert_eq!((c.gates().ops().len(), c.channels().len()), (2, 4));
        let (before, last) = &c.channels()[3];
        assert_eq!(*before, 2);
        assert_eq!(last.channel, Channel::ReadoutError);
        assert_eq!(last.params, vec![0.02, 0.03]);
        // A gate-only reader names the first channel.
        assert_eq!(
            parse(NOISY).unwrap_err().to_string(),
            "ops[1].channel: this file has noise channels; evaluate it with the density-matrix backend (json::parse_noisy)"
        );
        // A gate-only file reads the same through both.
        assert_eq!(
            parse_noisy(GOOD).unwrap().circuit.gates(),
            &parse(GOOD).unwrap().circuit
        );
    }

    #[test]
    fn channel_errors_name_the_op_and_field() {
        let e = |ops: &str| {
            parse_noisy(&format!(
                r#"{{"qubits": 2, "ops": [{{"gate": "h", "wires": [0]}}, {ops}]}}"#
            ))
            .unwrap_err()
            .to_string()
        };
        assert_eq!(
            e(r#"{"channel": "depolarizing", "wires": [0], "p": 1.5}"#),
            "ops[1].p: 1.5 is not a probability in [0, 1]"
        );
        assert_eq!(
            e(r#"{"channel": "readout_error", "wires": [0], "p01": 0.1, "p10": -0.1}"#),
            "ops[1].p10: -0.1 is not a probability in [0, 1]"
        );
        assert_eq!(
            e(r#"{"channel": "readout_error", "wires": [0], "p01": 0.1}"#),
            "ops[1]: channel readout_error needs `p10`"
        );
        assert_eq!(
            e(r#"{"channel": "depolarizing", "wires": [0], "gamma": 0.1}"#),
            "ops[1].gamma: channel depolarizing does not take `gamma` (it takes p)"
        );
        assert_eq!(
            e(r#"{"channel": "depolarise", "wires": [0], "p": 0.1}"#),
            "ops[1].channel: unknown channel `depolarise`"
        );
        assert_eq!(
            e(r#"{"channel": "depolarizing2", "wires": [0], "p": 0.1}"#),
            "ops[1].wires: channel depolarizing2 acts on 2 wire(s), got 1"
        );
        assert_eq!(
            e(r#"{"channel": "bit_flip", "wires": [3], "p": 0.1}"#),
            "ops[1].wires[0]: wire 3 out of range for 2 qubits"
        );
        assert_eq!(
            e(r#"{"gate": "h", "channel": "bit_flip", "wires": [0], "p": 0.1}"#),
            "ops[1]: give `gate` or `channel`, not both"
        );
        assert_eq!(e(r#"{"wires": [0]}"#), "ops[1]: give `gate` or `channel`");
        assert!(
            e(r#"{"gate": "rx", "wires": [0], "p": 0.1}"#)
                .starts_with("ops[1].p: `p` is a channel parameter")
        );
        assert!(
            e(r#"{"channel": "bit_flip", "wires": [0], "p": 1e999}"#)
                .contains("not a finite number"),
        );
    }
}
