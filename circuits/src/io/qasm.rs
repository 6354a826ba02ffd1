//! OpenQASM 2.0 export of a circuit with its angles bound to numbers (the path to real
//! hardware), and import of the same subset: one `qreg`, the gates of [`Gate`] by their QASM
//! names ([`Gate::qasm_name`]; `p` is accepted for `u1`), angle expressions with `pi`,
//! `+ - * /` and parentheses; `creg`, `barrier` and `measure` are skipped, as are `gate`
//! definitions (the exporter writes [`Gate::qasm_definition`] for the gates the original
//! qelib1.inc lacks, so Qiskit's `qasm2.loads` reads the file). Numbers are written with Rust's shortest
//! round-trip formatting, so export then import reproduces every angle bit for bit.

use crate::ir::circuit::{Angle, Circuit};
use crate::ir::error::CircuitError;
use crate::ir::gate::Gate;
use std::fmt::Write;
use thiserror::Error;

/// Why an OpenQASM 2.0 text was not read into a circuit.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum QasmError {
    /// The text is not OpenQASM this reader accepts.
    #[error("qasm line {line}: {message}")]
    Parse {
        /// The line at fault, counted from 1.
        line: usize,
        /// What is wrong there.
        message: String,
    },
    /// The text parsed, but the circuit it describes is invalid.
    #[error("qasm: {0}")]
    Circuit(#[from] CircuitError),
}

/// Export with angles bound to `params` and one sample's `inputs`.
pub fn export(circ: &Circuit, params: &[f64], inputs: &[f64]) -> Result<String, CircuitError> {
    let bound = circ.bind(params, inputs)?;
    let mut s = String::from("OPENQASM 2.0;\ninclude \"qelib1.inc\";\n");
    for g in Gate::ALL {
        if let Some(def) = g.qasm_definition()
            && bound.ops().iter().any(|o| o.gate == g)
        {
            s.push_str(def);
            s.push('\n');
        }
    }
    let _ = writeln!(s, "qreg q[{}];", bound.n_qubits());
    for op in bound.ops() {
        s.push_str(op.gate.qasm_name());
        if !op.angles.is_empty() {
            let a: Vec<String> = op
                .angles
                .iter()
                .map(|a| match a {
                    Angle::Const(v) => format!("{v}"),
                    _ => unreachable!("bound circuit"),
                })
                .collect();
            let _ = write!(s, "({})", a.join(","));
        }
        let w: Vec<String> = op.wires.iter().map(|w| format!("q[{w}]")).collect();
        let _ = writeln!(s, " {};", w.join(","));
    }
    Ok(s)
}

/// Import the subset written by [`export`] (all angles become [`Angle::Const`]).
pub fn import(text: &str) -> Result<Circuit, QasmError> {
    let text: String = text
        .lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n");
    let mut circ: Option<Circuit> = None;
    let mut reg = String::new();
    let mut pos = 0;
    // The line of each statement, counted on from the previous one (linear, not quadratic).
    let (mut line, mut counted) = (1, 0);
    while pos < text.len() {
        let rest = &text[pos..];
        let trimmed = rest.trim_start();
        if trimmed.is_empty() {
            break;
        }
        let start = pos + (rest.len() - trimmed.len());
        line += text[counted..start].matches('\n').count();
        counted = start;
        let err = |m: String| QasmError::Parse { line, message: m };
        if trimmed.starts_with("gate ") || trimmed.starts_with("opaque ") {
            let end = trimmed
                .find('}')
                .ok_or_else(|| err("unterminated gate definition".into()))?;
            pos = start + end + 1;
            continue;
        }
        let end = trimmed.find(';').ok_or_else(|| err("missing `;`".into()))?;
        let stmt = trimmed[..end].trim();
        pos = start + end + 1;
        let head = stmt
            .split(|c: char| c.is_whitespace() || c == '(')
            .next()
            .unwrap_or("");
        match head {
            "OPENQASM" | "include" | "creg" | "barrier" | "measure" | "reset" => continue,
            "qreg" => {
                if circ.is_some() {
                    return Err(err("only one qreg is supported".into()));
                }
                let body = stmt["qreg".len()..].trim();
                let (name, n) = parse_reg(body).ok_or_else(|| err(format!("bad qreg `{body}`")))?;
                reg = name;
                circ = Some(Circuit::new(n).map_err(|e| err(e.to_string()))?);
                continue;
            }
            _ => {}
        }
        let c = circ
            .as_mut()
            .ok_or_else(|| err("gate before qreg".into()))?;
        let gate = match head {
            "p" => Gate::P,
            h => Gate::ALL
                .into_iter()
                .find(|g| g.qasm_name() == h)
                .ok_or_else(|| err(format!("unsupported gate `{h}`")))?,
        };
        let after = stmt[head.len()..].trim_start();
        let (angles, args) = if let Some(inner) = after.strip_prefix('(') {
            let close =
                matching_paren(inner).ok_or_else(|| err("unbalanced parentheses".into()))?;
            let exprs = split_top(&inner[..close]);
            let mut v = Vec::new();
            for e in exprs {
                v.push(Angle::Const(
                    eval(&e).map_err(|m| err(format!("angle `{}`: {m}", e.trim())))?,
                ));
            }
            (v, inner[close + 1..].trim())
        } else {
            (Vec::new(), after)
        };
        let mut wires = Vec::new();
        for a in args.split(',') {
            let (name, idx) =
                parse_reg(a.trim()).ok_or_else(|| err(format!("bad qubit `{}`", a.trim())))?;
            if name != reg {
                return Err(err(format!("unknown register `{name}`")));
            }
            wires.push(idx);
        }
        c.push(gate, &wires, &angles)
            .map_err(|e| err(e.to_string()))?;
    }
    circ.ok_or(QasmError::Parse {
        line: 1,
        message: "no qreg".into(),
    })
}

fn parse_reg(s: &str) -> Option<(String, usize)> {
    let (name, rest) = s.split_once('[')?;
    let idx = rest.strip_suffix(']')?.trim().parse().ok()?;
    Some((name.trim().to_string(), idx))
}

fn matching_paren(s: &str) -> Option<usize> {
    let mut depth = 0;
    for (i, ch) in s.char_indices() {
        match ch {
            '(' => depth += 1,
            ')' if depth == 0 => return Some(i),
            ')' => depth -= 1,
            _ => {}
        }
    }
    None
}

fn split_top(s: &str) -> Vec<String> {
    let (mut out, mut cur, mut depth) = (Vec::new(), String::new(), 0);
    for ch in s.chars() {
        match ch {
            '(' => depth += 1,
            ')' => depth -= 1,
            ',' if depth == 0 => {
                out.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        cur.push(ch);
    }
    out.push(cur);
    out
}

/// Nesting (parentheses and signs) an angle expression may have: the recursion is bounded,
/// so a hostile file is an error, not a stack overflow.
const MAX_DEPTH: usize = 256;

/// A tiny recursive-descent evaluator: `expr = term (('+'|'-') term)*`,
/// `term = unary (('*'|'/') unary)*`, `unary = '-' unary | atom`, `atom = number | pi | (expr)`.
fn eval(s: &str) -> Result<f64, String> {
    let toks: Vec<char> = s.chars().filter(|c| !c.is_whitespace()).collect();
    let mut p = Parser {
        t: &toks,
        i: 0,
        depth: 0,
    };
    let v = p.expr()?;
    if p.i != toks.len() {
        return Err(format!(
            "unexpected `{}`",
            toks[p.i..].iter().collect::<String>()
        ));
    }
    if !v.is_finite() {
        return Err("not finite".into());
    }
    Ok(v)
}

struct Parser<'a> {
    t: &'a [char],
    i: usize,
    depth: usize,
}

impl Parser<'_> {
    fn peek(&self) -> Option<char> {
        self.t.get(self.i).copied()
    }
    fn expr(&mut self) -> Result<f64, String> {
        let mut v = self.term()?;
        while let Some(op @ ('+' | '-')) = self.peek() {
            self.i += 1;
            let r = self.term()?;
            v = if op == '+' { v + r } else { v - r };
        }
        Ok(v)
    }
    fn term(&mut self) -> Result<f64, String> {
        let mut v = self.unary()?;
        while let Some(op @ ('*' | '/')) = self.peek() {
            self.i += 1;
            let r = self.unary()?;
            v = if op == '*' { v * r } else { v / r };
        }
        Ok(v)
    }
    fn unary(&mut self) -> Result<f64, String> {
        // Every level of nesting passes through here.
        if self.depth == MAX_DEPTH {
            return Err(format!("nested deeper than {MAX_DEPTH} levels"));
        }
        self.depth += 1;
        let v = match self.peek() {
            Some('-') => {
                self.i += 1;
                self.unary().map(|v| -v)
            }
            Some('+') => {
                self.i += 1;
                self.unary()
            }
            _ => self.atom(),
        };
        self.depth -= 1;
        v
    }
    fn atom(&mut self) -> Result<f64, String> {
        match self.peek() {
            Some('(') => {
                self.i += 1;
                let v = self.expr()?;
                if self.peek() != Some(')') {
                    return Err("missing `)`".into());
                }
                self.i += 1;
                Ok(v)
            }
            Some('p') => {
                if self.t.get(self.i + 1) == Some(&'i') {
                    self.i += 2;
                    Ok(std::f64::consts::PI)
                } else {
                    Err("expected `pi`".into())
                }
            }
            Some(c) if c.is_ascii_digit() || c == '.' => {
                let start = self.i;
                while let Some(c) = self.peek() {
                    let exp_sign =
                        (c == '-' || c == '+') && matches!(self.t.get(self.i - 1), Some('e' | 'E'));
                    if c.is_ascii_digit() || c == '.' || c == 'e' || c == 'E' || exp_sign {
                        self.i += 1;
                    } else {
                        break;
                    }
                }
                let s: String = self.t[start..self.i].iter().collect();
                s.parse::<f64>().map_err(|_| format!("bad number `{s}`"))
            }
            other => Err(format!("unexpected {other:?}")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::Parallelism;
    use crate::{engines::reference, evaluate};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn round_trip_reproduces_ops_and_state() {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        for n in [1usize, 2, 4] {
            let circ = crate::tests::random_circuit(&mut rng, n, 60, 4, 2);
            let params: Vec<f64> = (0..4).map(|_| rng.random_range(-3.0..3.0)).collect();
            let inputs: Vec<f64> = (0..2).map(|_| rng.random_range(-3.0..3.0)).collect();
            let text = export(&circ, &params, &inputs).unwrap();
            let back = import(&text).unwrap();
            let bound = circ.bind(&params, &inputs).unwrap();
            assert_eq!(back, bound, "ops and angles survive bit for bit");
            // Bit for bit on the per-gate path (same angles, same arithmetic). The fused path
            // groups shared and per-sample factors differently once inputs are bound, so
            // there the two agree to rounding.
            let run = |c: &Circuit, p: &[f64], x: &[f64]| {
                reference::simulate::forward(c, p, x, 1, Parallelism::Serial).unwrap()
            };
            assert_eq!(run(&circ, &params, &inputs), run(&back, &[], &[]));
            let s0 = evaluate::forward(&circ, &params, &inputs, 1, Parallelism::Serial).unwrap();
            let s1 = evaluate::forward::<f64>(&back, &[], &[], 1, Parallelism::Serial).unwrap();
            assert!(s0.max_abs_diff(&s1) < 1e-13);
        }
    }

    #[test]
    fn imports_expressions_and_reports_lines() {
        let c = import("OPENQASM 2.0;\ninclude \"qelib1.inc\";\nqreg r[2];\ncreg c[2];\nu1(-pi/2) r[0];\nrx(2*(pi-1)+1e-3) r[1];\ncx r[0],r[1];\nmeasure r[0] -> c[0];\n").unwrap();
        assert_eq!(c.ops()[0].gate, Gate::P);
        assert_eq!(
            import("qreg q[1]; p(0.5) q[0];").unwrap().ops()[0].gate,
            Gate::P
        );
        assert_eq!(
            c.ops()[0].angles,
            vec![Angle::Const(-std::f64::consts::FRAC_PI_2)]
        );
        assert_eq!(
            c.ops()[1].angles,
            vec![Angle::Const(2.0 * (std::f64::consts::PI - 1.0) + 1e-3)]
        );
        let e = import("OPENQASM 2.0;\nqreg q[2];\nfoo q[0];\n").unwrap_err();
        assert_eq!(e.to_string(), "qasm line 3: unsupported gate `foo`");
        let e = import("qreg q[2];\nh q[2];\n").unwrap_err();
        assert!(
            e.to_string()
                .starts_with("qasm line 2: op 0: wire 2 out of range"),
            "{e}"
        );
    }

    #[test]
    fn deep_nesting_is_an_error_and_long_files_import_in_linear_time() {
        // Found with oversized inputs while fuzzing (fuzz/README.md): the recursion had no bound
        // and overflowed the stack.
        for expr in [
            format!("{}1{}", "(".repeat(100_000), ")".repeat(100_000)),
            format!("{}1", "-".repeat(100_000)),
        ] {
            let e = import(&format!("qreg q[1];\nrx({expr}) q[0];\n")).unwrap_err();
            assert!(
                e.to_string().starts_with("qasm line 2: angle `")
                    && e.to_string().ends_with("nested deeper than 256 levels"),
                "{e}"
            );
        }
        let ok = format!("{}pi{}", "(-".repeat(100), ")".repeat(100));
        let c = import(&format!("qreg q[1];\nrx({ok}) q[0];\n")).unwrap();
        assert_eq!(c.ops()[0].angles, vec![Angle::Const(std::f64::consts::PI)]);
        // 200k statements: the line of each was counted from the top of the file (quadratic,
        // minutes); now counted on from the previous statement.
        let long = format!("qreg q[1];\n{}x q[1];\n", "h q[0];\n".repeat(200_000));
        let t = std::time::Instant::now();
        let e = import(&long).unwrap_err();
        assert!(e.to_string().starts_with("qasm line 200002: "), "{e}");
        assert!(t.elapsed().as_secs_f64() < 10.0, "{:?}", t.elapsed());
    }
}
