//! The intermediate representation, the crate's bottom layer: what a circuit is, with no
//! simulation in it. The gate table ([`gate`]), the noise-channel table ([`channel`]), the
//! circuit and its resolved angles ([`circuit`]), noisy circuits and noise models ([`noise`]),
//! observables ([`observable`]), circuit templates ([`templates`]) with amplitude encoding's gates ([`amplitude`]) and the error type
//! ([`error`]). Nothing here imports another layer.

pub mod amplitude;
pub mod channel;
pub mod circuit;
pub mod error;
pub mod gate;
pub mod noise;
pub mod observable;
pub mod templates;
