//! OpenQASM 2.0 export (angles bound to numbers) and import of the same subset.
