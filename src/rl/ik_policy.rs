//! The paper's deterministic inverse-kinematics benchmark (section 4, Algorithm 2) for the
//! two-link arm: the policy ([`IkPolicy`]), the episode runner ([`run_benchmark`]), the grid
//! search over its gains ([`grid_search`]) and the statistics table ([`Describe`]).
//!
//! # Angles
//! As in the environment ([`crate::rl::env::arm`]): `theta`, `phi` are the absolute angles of
//! link 1 and link 2 from the downward vertical, growing clockwise, in `[0, 2 pi)`; a link at
//! angle `a` points along `(-sin a, -cos a)`. A positive action turns a joint
//! counter-clockwise, i.e. *decreases* these angles.
//!
//! # Target configuration
//! With both links of length `L` and the target at `x_t` (distance `d_c` from the centre), the
//! links and `x_t` form an isosceles triangle with base angle `alpha = acos(d_c / 2L)`. With
//! `beta = atan2(-x_t, -y_t) mod 2 pi` the clockwise-from-down direction of the target, the two
//! configurations are
//!
//! ```text
//! theta*_1 = (beta - alpha + 2 pi) mod 2 pi,   phi*_1 = (beta + alpha) mod 2 pi
//! theta*_2 = (beta + alpha - 2 pi) mod 2 pi,   phi*_2 = (beta - alpha) mod 2 pi
//! ```
//!
//! (`phi*_i` is the direction from the middle joint `L u(theta*_i)` to the target). The one with
//! the smaller `delta_i = pi - | |theta*_i - theta_0| - pi |` is chosen (`theta_0 = 0`, the rest
//! position; ties go to configuration 1).
//!
//! # Actions (Algorithm 2)
//! `dtheta = theta* - theta`, `dphi = phi* - phi`, `s(x) = sign(|x| - pi)`:
//!
//! ```text
//! inertia form:  (a_m, a_e) = (c1 s(dtheta) dtheta, -c2 dphi)
//!     used when theta* < pi and theta* < phi* < theta* + pi,
//!            or theta* >= pi and theta* - pi < phi* < theta*;
//! short form:    (a_m, a_e) = (c1 s(dtheta) dtheta,  c2 s(dphi) dphi)   otherwise.
//! ```
//!
//! `s(dtheta) dtheta` has the sign that turns link 1 the short way round with counter-clockwise
//! actions and clockwise angles (for `|dtheta| < pi`, `-dtheta`). `s(0)` (an exact half turn) is
//! taken as `+1`, so that case is not a standstill.
//!
//! # The exact-arithmetic trap and its explicit tie-break
//! In the inertia form with `theta* >= pi`, link 1 turns counter-clockwise through `0 = 2 pi`
//! and link 2 is meant to turn counter-clockwise with it. At the first step `phi = 0` and both
//! actions saturate (`a_m = +1`, `a_e = -1`): joint 2's relative motion cancels link 1's exactly,
//! so `phi` stays at 0 (or wobbles by solver noise on either side of it). Read literally in
//! `[0, 2 pi)`, `phi = 0` makes `-c2 dphi` turn link 2 clockwise the long way round (episodes of
//! 100+ steps); Box2D's drift in the paper's environment happened to push `phi` just below
//! `2 pi` and hid this. Here the inertia form reads `phi` explicitly in the half-turn window
//! around `theta*`:
//!
//! ```text
//! phi' = theta* + w(phi - theta*),   w into [-pi, pi) if theta* < pi,  into (-pi, pi] if theta* >= pi,
//! dphi = phi* - phi'
//! ```
//!
//! so at the start `phi' = 0` for `theta* < pi` and `phi' = 2 pi` for `theta* >= pi` (the two
//! branches are mirror images of each other), whatever the solver noise. Away from the start it
//! equals the literal rule, since `phi` stays between its start and `phi*` within that window.
//!
//! # Statistics
//! [`Describe`] is pandas' `describe()`: `std` is the sample standard deviation (`n - 1`), and
//! the quantiles use linear interpolation between order statistics (pandas' and numpy's
//! default, Hyndman-Fan type 7): `q(p) = x[k] + (h - k)(x[k+1] - x[k])` with `h = (n - 1) p`,
//! `k = floor(h)`, on the sorted sample `x[0..n]`.

use std::f64::consts::{PI, TAU};

use rayon::prelude::*;
use serde::Serialize;

use super::env::{ArmConfig, ArmEnv, Env, EnvError};

/// The `c1` values of the grid search (`qsac ik-benchmark --grid`): proportional gains up to 1,
/// i.e. link 1's action saturates beyond one radian of error.
pub const GRID_C1: [f64; 4] = [0.25, 0.5, 0.75, 1.0];
/// The `c2` values of the grid search.
pub const GRID_C2: [f64; 4] = [0.5, 1.0, 2.0, 4.0];

/// Default gains: the best pair of the grid [`GRID_C1`] x [`GRID_C2`] (highest mean return
/// over 8000 episodes, seed 0, no failure). Within it the return grows with both gains and
/// flattens for `c2 >= 2`. Larger `c1` keeps improving the return towards bang-bang control
/// (`c1 = c2 = 4`: 28.2 steps, return -15.70, 10% better than the paper's table), so the
/// paper's search evidently stopped at `c1 = 1`; this grid does the same and reproduces the
/// paper's table (30.08 steps, return -16.95 against 30.25 and -17.40).
pub const DEFAULT_C1: f64 = 1.0;
/// Default `c2` (see [`DEFAULT_C1`]).
pub const DEFAULT_C2: f64 = 4.0;

/// Wraps into `[0, 2 pi)`.
fn wrap_tau(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w >= TAU { 0.0 } else { w }
}

/// The deterministic policy of Algorithm 2 for a two-link arm.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct IkPolicy {
    /// Gain of link 1's action (`a_m = c1 s(dtheta) dtheta`; see the module docs).
    pub c1: f64,
    /// Gain of link 2's action (`a_e = -c2 dphi` or `c2 s(dphi) dphi`; see the module docs).
    pub c2: f64,
    /// Length of each link.
    pub link_length: f64,
    /// Angle of link 1 at reset (0: hanging down).
    pub theta0: f64,
    /// Read `phi` literally in `[0, 2 pi)` in the inertia form, without the tie-break of the
    /// module docs. Off by default; it exists to show the trap.
    pub literal_phi: bool,
}

impl IkPolicy {
    /// The policy for `config` (which must have two links) with gains `c1`, `c2`.
    pub fn new(config: &ArmConfig, c1: f64, c2: f64) -> Result<Self, EnvError> {
        if config.n_links != 2 {
            return Err(EnvError::InvalidConfig {
                field: "n_links",
                value: config.n_links.to_string(),
                reason: "the inverse-kinematics benchmark is for two links",
            });
        }
        Ok(Self {
            c1,
            c2,
            link_length: config.link_length as f64,
            theta0: 0.0,
            literal_phi: false,
        })
    }

    /// Both ideal configurations `[(theta*_1, phi*_1), (theta*_2, phi*_2)]` for a target.
    /// A target beyond the reach gives the stretched-out arm (`alpha = 0`).
    pub fn configurations(&self, target: [f64; 2]) -> [(f64, f64); 2] {
        let [xt, yt] = target;
        let dc = xt.hypot(yt);
        let alpha = (dc / (2.0 * self.link_length)).min(1.0).acos();
        let beta = wrap_tau((-xt).atan2(-yt));
        [
            (wrap_tau(beta - alpha + TAU), wrap_tau(beta + alpha)),
            (wrap_tau(beta + alpha - TAU), wrap_tau(beta - alpha)),
        ]
    }

    /// The target configuration `(theta*, phi*)`: the one closest to `theta0`.
    pub fn target_configuration(&self, target: [f64; 2]) -> (f64, f64) {
        let delta = |t: f64| PI - ((t - self.theta0).abs() - PI).abs();
        let [c1, c2] = self.configurations(target);
        if delta(c2.0) < delta(c1.0) { c2 } else { c1 }
    }

    /// The actions `[a_m, a_e]` (unclipped) for an arm observation
    /// `[x_t, y_t, x_e, y_e, theta, phi]`.
    pub fn act(&self, obs: &[f32]) -> [f32; 2] {
        let target = [obs[0] as f64, obs[1] as f64];
        let (theta, phi) = (obs[4] as f64, obs[5] as f64);
        let (ts, ps) = self.target_configuration(target);
        // s(x) = sign(|x| - pi) with s = +1 at an exact half turn.
        let s = |x: f64| if x.abs() - PI >= 0.0 { 1.0 } else { -1.0 };
        let dtheta = ts - theta;
        let a_m = self.c1 * s(dtheta) * dtheta;
        let inertia = if ts < PI {
            ts < ps && ps < ts + PI
        } else {
            ts - PI < ps && ps < ts
        };
        let a_e = if inertia && self.literal_phi {
            -self.c2 * (ps - phi)
        } else if inertia {
            // The explicit tie-break of the module docs: phi read within a half turn of theta*.
            let rel = phi - ts;
            let w = if ts < PI {
                (rel + PI).rem_euclid(TAU) - PI // [-pi, pi)
            } else {
                PI - (PI - rel).rem_euclid(TAU) // (-pi, pi]
            };
            -self.c2 * (ps - (ts + w))
        } else {
            let dphi = ps - phi;
            self.c2 * s(dphi) * dphi
        };
        [a_m as f32, a_e as f32]
    }
}

/// One benchmark episode.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EpisodeRecord {
    /// Target position, in metres.
    pub target: [f32; 2],
    /// Steps taken (the episode's limit if it failed).
    pub steps: usize,
    /// Sum of the rewards (accumulated in f64).
    pub ret: f64,
    /// Reached the target before truncation.
    pub solved: bool,
}

/// The seed of episode `i` of a run seeded `seed` (SplitMix64 of both), so that episodes can
/// run in any order or in parallel and the run stays the same.
pub fn episode_seed(seed: u64, i: u64) -> u64 {
    let mut z = seed ^ i.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Runs one episode of `policy` from `env.reset(Some(seed))`.
pub fn run_episode(
    env: &mut ArmEnv,
    policy: &IkPolicy,
    seed: u64,
) -> Result<EpisodeRecord, EnvError> {
    let mut obs = [0.0f32; 6];
    env.reset_into(Some(seed), &mut obs)?;
    let target = env.target();
    let mut ret = 0.0f64;
    let mut steps = 0;
    loop {
        let a = policy.act(&obs);
        let t = env.step_into(&a, &mut obs)?;
        steps += 1;
        ret += t.reward as f64;
        if t.done() {
            return Ok(EpisodeRecord {
                target,
                steps,
                ret,
                solved: t.terminated,
            });
        }
    }
}

/// pandas-style summary of a sample (see the module docs for the definitions).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Describe {
    /// Number of values.
    pub count: usize,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (`n - 1` in the denominator, as pandas).
    pub std: f64,
    /// Smallest value.
    pub min: f64,
    /// 25th percentile (linear interpolation).
    pub p25: f64,
    /// Median.
    pub p50: f64,
    /// 75th percentile.
    pub p75: f64,
    /// Largest value.
    pub max: f64,
}

/// The `p` quantile (`0 <= p <= 1`) of an ascending, non-empty sample, linear interpolation.
pub fn quantile_sorted(sorted: &[f64], p: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * p;
    let k = h.floor() as usize;
    if k + 1 >= sorted.len() {
        return sorted[sorted.len() - 1];
    }
    sorted[k] + (h - k as f64) * (sorted[k + 1] - sorted[k])
}

impl Describe {
    /// Summary of `values`; an empty sample gives count 0 and NaN elsewhere.
    pub fn of(values: &[f64]) -> Self {
        let n = values.len();
        if n == 0 {
            let nan = f64::NAN;
            return Self {
                count: 0,
                mean: nan,
                std: nan,
                min: nan,
                p25: nan,
                p50: nan,
                p75: nan,
                max: nan,
            };
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let var = if n > 1 {
            values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64
        } else {
            f64::NAN
        };
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        Self {
            count: n,
            mean,
            std: var.sqrt(),
            min: sorted[0],
            p25: quantile_sorted(&sorted, 0.25),
            p50: quantile_sorted(&sorted, 0.5),
            p75: quantile_sorted(&sorted, 0.75),
            max: sorted[n - 1],
        }
    }
}

/// The result of a benchmark run: the paper's table 2 and the episodes behind it.
#[derive(Clone, Debug, Serialize)]
pub struct BenchmarkReport {
    /// Steps per episode.
    pub steps: Describe,
    /// Return per episode.
    #[serde(rename = "return")]
    pub ret: Describe,
    /// Episodes truncated without reaching the target.
    pub failed: usize,
    /// The episodes summarised (not serialised).
    #[serde(skip)]
    pub episodes: Vec<EpisodeRecord>,
}

impl BenchmarkReport {
    /// Summarise `episodes` (steps, returns, failures).
    pub fn from_episodes(episodes: Vec<EpisodeRecord>) -> Self {
        let steps: Vec<f64> = episodes.iter().map(|e| e.steps as f64).collect();
        let rets: Vec<f64> = episodes.iter().map(|e| e.ret).collect();
        Self {
            steps: Describe::of(&steps),
            ret: Describe::of(&rets),
            failed: episodes.iter().filter(|e| !e.solved).count(),
            episodes,
        }
    }

    /// The table in the paper's layout.
    pub fn table(&self) -> String {
        let mut s = format!("{:>8} {:>12} {:>12}\n", "", "Steps", "Return");
        let rows: [(&str, f64, f64); 8] = [
            ("count", self.steps.count as f64, self.ret.count as f64),
            ("mean", self.steps.mean, self.ret.mean),
            ("std", self.steps.std, self.ret.std),
            ("min", self.steps.min, self.ret.min),
            ("25%", self.steps.p25, self.ret.p25),
            ("50%", self.steps.p50, self.ret.p50),
            ("75%", self.steps.p75, self.ret.p75),
            ("max", self.steps.max, self.ret.max),
        ];
        for (name, a, b) in rows {
            s += &format!("{name:>8} {a:>12.3} {b:>12.3}\n");
        }
        s += &format!("{:>8} {:>12}\n", "failed", self.failed);
        s
    }
}

/// Runs `episodes` episodes of `policy` (episode `i` reset with [`episode_seed`]`(seed, i)`),
/// in parallel on rayon's pool; the result does not depend on the thread count. `progress` is
/// called with the number of episodes finished so far (from worker threads).
pub fn run_benchmark(
    config: &ArmConfig,
    policy: &IkPolicy,
    episodes: usize,
    seed: u64,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<BenchmarkReport, EnvError> {
    const CHUNK: usize = 64;
    let done = std::sync::atomic::AtomicUsize::new(0);
    let chunks: Vec<Vec<EpisodeRecord>> = (0..episodes.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut env = ArmEnv::new(config.clone(), seed)?;
            let range = c * CHUNK..((c + 1) * CHUNK).min(episodes);
            let n = range.len();
            let out = range
                .map(|i| run_episode(&mut env, policy, episode_seed(seed, i as u64)))
                .collect::<Result<Vec<_>, _>>()?;
            progress(done.fetch_add(n, std::sync::atomic::Ordering::Relaxed) + n);
            Ok(out)
        })
        .collect::<Result<_, EnvError>>()?;
    Ok(BenchmarkReport::from_episodes(
        chunks.into_iter().flatten().collect(),
    ))
}

/// One point of the gain grid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct GridPoint {
    /// Link 1's gain.
    pub c1: f64,
    /// Link 2's gain.
    pub c2: f64,
    /// Mean steps per episode.
    pub steps_mean: f64,
    /// Mean return.
    pub return_mean: f64,
    /// Episodes that failed (truncated).
    pub failed: usize,
}

/// Evaluates every `(c1, c2)` pair on the same episodes; the best is the highest mean return
/// among the pairs with no failed episode ([`best_point`]).
pub fn grid_search(
    config: &ArmConfig,
    c1s: &[f64],
    c2s: &[f64],
    episodes: usize,
    seed: u64,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Vec<GridPoint>, EnvError> {
    let mut points = Vec::with_capacity(c1s.len() * c2s.len());
    for &c1 in c1s {
        for &c2 in c2s {
            let policy = IkPolicy::new(config, c1, c2)?;
            let r = run_benchmark(config, &policy, episodes, seed, &|_| {})?;
            points.push(GridPoint {
                c1,
                c2,
                steps_mean: r.steps.mean,
                return_mean: r.ret.mean,
                failed: r.failed,
            });
            progress(points.len());
        }
    }
    Ok(points)
}

/// The highest mean return among points without failures (ties: the first).
pub fn best_point(points: &[GridPoint]) -> Option<GridPoint> {
    points
        .iter()
        .filter(|p| p.failed == 0)
        .fold(None, |best: Option<GridPoint>, p| match best {
            Some(b) if b.return_mean >= p.return_mean => Some(b),
            _ => Some(*p),
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn policy() -> IkPolicy {
        IkPolicy::new(&ArmConfig::default(), DEFAULT_C1, DEFAULT_C2).unwrap()
    }

    /// Forward kinematics with the environment's convention, in f64.
    fn fk(theta: f64, phi: f64) -> [f64; 2] {
        [
            -0.5 * (theta.sin() + phi.sin()),
            -0.5 * (theta.cos() + phi.cos()),
        ]
    }

    #[test]
    fn both_configurations_reach_the_target() {
        let p = policy();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for _ in 0..1000 {
            let (r, a) = (0.95 * rng.random::<f64>().sqrt(), TAU * rng.random::<f64>());
            let target = [r * a.cos(), r * a.sin()];
            for (t, ph) in p.configurations(target) {
                assert!((0.0..TAU).contains(&t) && (0.0..TAU).contains(&ph));
                let e = fk(t, ph);
                assert!(
                    (e[0] - target[0]).abs() < 1e-9 && (e[1] - target[1]).abs() < 1e-9,
                    "{target:?}"
                );
                // phi* is the direction from the middle joint to the target.
                let m = [-0.5 * t.sin(), -0.5 * t.cos()];
                let dir = wrap_tau((-(target[0] - m[0])).atan2(-(target[1] - m[1])));
                let diff = (dir - ph + PI).rem_euclid(TAU) - PI;
                assert!(diff.abs() < 1e-9);
            }
        }
    }

    #[test]
    fn chosen_configuration_is_closest_to_rest() {
        let p = policy();
        // Target at (0.5, -0.5): to the right and below. beta = atan2(-0.5, 0.5) = -pi/4 -> 7pi/4,
        // d_c = sqrt(1/2), alpha = acos(sqrt(1/2)) = pi/4: configurations (3pi/2, 0) and (0, 3pi/2).
        let [c1, c2] = p.configurations([0.5, -0.5]);
        assert!((c1.0 - 1.5 * PI).abs() < 1e-12 && c1.1.min(TAU - c1.1) < 1e-12);
        assert!(c2.0.min(TAU - c2.0) < 1e-12 && (c2.1 - 1.5 * PI).abs() < 1e-12);
        // Link 1 already hangs at theta = 0: configuration 2 (delta = 0) is chosen.
        let (t, _) = p.target_configuration([0.5, -0.5]);
        assert!(t.min(TAU - t) < 1e-12);
    }

    #[test]
    fn action_signs_turn_the_short_way() {
        let p = policy();
        // Target just left of straight down-left: theta* small and positive (clockwise): link 1
        // must turn clockwise, a negative (clockwise) action.
        let target = [-0.6f32, -0.6];
        let (ts, _) = p.target_configuration([target[0] as f64, target[1] as f64]);
        assert!(ts > 0.0 && ts < PI);
        let a = p.act(&[target[0], target[1], 0.0, -1.0, 0.0, 0.0]);
        assert!(a[0] < 0.0);
        // The mirror image: theta* > pi, link 1 turns counter-clockwise.
        let a = p.act(&[0.6, -0.6, 0.0, -1.0, 0.0, 0.0]);
        assert!(a[0] > 0.0);
    }

    #[test]
    fn tie_break_sends_link_2_with_link_1() {
        // A target whose configuration has theta* >= pi in the inertia form.
        let p = policy();
        let target = [0.3f32, 0.2];
        let (ts, ps) = p.target_configuration([target[0] as f64, target[1] as f64]);
        assert!(
            ts >= PI && ts - PI < ps && ps < ts,
            "({ts}, {ps}) is the inertia case"
        );
        for phi in [0.0f32, 1e-6, TAU as f32 - 1e-6] {
            let a = p.act(&[target[0], target[1], 0.0, -1.0, 0.0, phi]);
            assert!(
                a[0] > 0.0 && a[1] > 0.0,
                "phi = {phi}: link 2 turns counter-clockwise too, {a:?}"
            );
        }
        let literal = IkPolicy {
            literal_phi: true,
            ..p
        };
        assert!(
            literal.act(&[target[0], target[1], 0.0, -1.0, 0.0, 0.0])[1] < 0.0,
            "the trap"
        );
    }

    #[test]
    fn describe_matches_pandas() {
        // pandas.Series([1, 2, 3, 4]).describe(): mean 2.5, std sqrt(5/3), 25% 1.75, 50% 2.5, 75% 3.25.
        let d = Describe::of(&[4.0, 1.0, 3.0, 2.0]);
        assert_eq!((d.count, d.mean, d.min, d.max), (4, 2.5, 1.0, 4.0));
        assert!((d.std - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert_eq!((d.p25, d.p50, d.p75), (1.75, 2.5, 3.25));
        let one = Describe::of(&[7.0]);
        assert_eq!((one.p25, one.p75, one.max), (7.0, 7.0, 7.0));
        assert!(one.std.is_nan());
        assert_eq!(Describe::of(&[]).count, 0);
    }

    #[test]
    fn benchmark_is_deterministic_and_thread_independent() {
        let cfg = ArmConfig::default();
        let p = policy();
        let a = run_benchmark(&cfg, &p, 130, 3, &|_| {}).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let b = pool.install(|| run_benchmark(&cfg, &p, 130, 3, &|_| {}).unwrap());
        assert_eq!(a.episodes, b.episodes);
        assert_eq!(a.failed, 0);
        assert_eq!(a.steps.count, 130);
        // Distinct episode seeds give distinct targets.
        assert_ne!(a.episodes[0].target, a.episodes[1].target);
    }

    #[test]
    fn best_point_skips_failures() {
        let pt = |c1, r, failed| GridPoint {
            c1,
            c2: 1.0,
            steps_mean: 0.0,
            return_mean: r,
            failed,
        };
        let best = best_point(&[pt(1.0, -20.0, 0), pt(2.0, -10.0, 3), pt(3.0, -15.0, 0)]).unwrap();
        assert_eq!(best.c1, 3.0);
        assert!(best_point(&[pt(1.0, 0.0, 1)]).is_none());
    }
}
