//! The planar N-link robotic arm of the paper's section 4 on rapier2d: its config (defaults are
//! the paper's table 1), physics, observation, reward and episode rules.
//!
//! # Geometry and angle conventions
//! Joint 1 is fixed at the origin; link `i` (length `L`) hangs from joint `i` to joint `i + 1`;
//! the last joint is the end effector. The angle `theta_i` of link `i` is **absolute**, measured
//! from the downward vertical and growing **clockwise**, in `[0, 2 pi)`. Link `i` points along
//! `u(theta_i) = (-sin theta_i, -cos theta_i)`, so the joint positions are
//!
//! ```text
//! p_0 = (0, 0),   p_{i+1} = p_i + L u(theta_i),   end effector x_e = p_N.
//! ```
//!
//! For two links, `theta = theta_1`, `phi = theta_2` (phi is *not* the joint-2 angle), and
//! `x_e = -L (sin theta + sin phi)`, `y_e = -L (cos theta + cos phi)`.
//! A rapier body rotation `psi` (counter-clockwise) gives `theta = (-psi) mod 2 pi`.
//!
//! # Observation (`4 + N` values, `f32`)
//! `[x_t, y_t, x_e, y_e, theta_1, ..., theta_N]`: target, end effector, absolute link angles.
//!
//! # Action (`N` values)
//! `a_i` in `[-1, 1]` (clipped; NaN or infinity is an error). The velocity motor of joint `i`
//! drives that joint's **relative** angular velocity (link `i` relative to link `i - 1`, or to
//! the ground for `i = 1`) towards `max_joint_velocity * a_i`, counter-clockwise positive, with
//! its torque bounded by `max_joint_torque`. Note the sign: a positive action *decreases* the
//! clockwise angles of the observation.
//!
//! # Episode
//! Reset: the arm hangs straight down at rest (all `theta_i = 0`); the target is uniform in area
//! on the disk of radius `target_radius_fraction * N * L` (radius `R sqrt(U)`, angle `2 pi V`).
//! After each step, with `d = |x_e - x_t|`: reward `-d` while `d > threshold`, otherwise reward
//! `reach_reward` (+5) and `terminated`. `truncated` once `max_steps` steps have passed without
//! termination (a "failed" episode).
//!
//! # Physics
//! A multibody (reduced-coordinate) chain of revolute joints rooted at a fixed ground body,
//! links without colliders (so no self-collision and no broad phase), never sleeping (a sleeping
//! body silently ignores a new motor target). Mass properties: a uniform `width x L` rectangle.
//! The motor factor (`motor_factor`, default 1e6, with 16 solver iterations) is large so the joint reaches its target speed
//! within one step. After every step the state is checked: a non-finite or quarantined body
//! and a hinge gap above 1 mm are errors.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier2d::prelude::*;
use serde::{Deserialize, Serialize};

use super::render::{ArmView, render_rgb};
use super::{BoxSpace, Env, EnvError, Frame, Transition};

/// Parameters of the arm environment. The defaults are the paper's table 1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ArmConfig {
    /// Number of links (the paper uses 2).
    pub n_links: usize,
    /// Mass of each link, kg.
    pub link_mass: f32,
    /// Length ("height") of each link, m.
    pub link_length: f32,
    /// Width of each link, m (enters the moment of inertia and the drawing).
    pub link_width: f32,
    /// Steps per episode before truncation.
    pub max_steps: usize,
    /// Simulation and animation rate; the time step is `1 / fps` s.
    pub fps: f32,
    /// End-effector-to-target distance at which the target counts as reached, m.
    pub threshold: f32,
    /// Motor speed for an action of magnitude 1, rad/s.
    pub max_joint_velocity: f32,
    /// Torque bound of each joint motor, N m.
    pub max_joint_torque: f32,
    /// Gravity along y, m/s^2.
    pub gravity: f32,
    /// Targets are drawn on the disk of this fraction of the reach `N L`.
    pub target_radius_fraction: f32,
    /// Reward for reaching the target.
    pub reach_reward: f32,
    /// rapier's velocity-motor factor (damping); large means the target speed is reached
    /// within one step (1e6 with 16 iterations: within 0.01% of 2.5 rad/s in the first step;
    /// 1e4 with 4 iterations leaves a 2% error and couples the joints).
    pub motor_factor: f32,
    /// rapier's internal PGS iterations of the multibody joint solver (its
    /// `num_internal_pgs_iterations`); more iterations decouple the two motors.
    pub solver_iterations: usize,
}

impl Default for ArmConfig {
    fn default() -> Self {
        Self {
            n_links: 2,
            link_mass: 0.01,
            link_length: 0.5,
            link_width: 0.1,
            max_steps: 250,
            fps: 50.0,
            threshold: 0.25,
            max_joint_velocity: 2.5,
            max_joint_torque: 1000.0,
            gravity: -9.81,
            target_radius_fraction: 0.95,
            reach_reward: 5.0,
            motor_factor: 1e6,
            solver_iterations: 16,
        }
    }
}

impl ArmConfig {
    /// The arm's reach `N L`.
    pub fn reach(&self) -> f32 {
        self.n_links as f32 * self.link_length
    }

    /// The time step `1 / fps`, s.
    pub fn dt(&self) -> f32 {
        1.0 / self.fps
    }

    /// Rejects configs the physics cannot run (non-positive sizes, no links, ...).
    pub fn validate(&self) -> Result<(), EnvError> {
        fn bad(field: &'static str, value: impl ToString, reason: &'static str) -> EnvError {
            EnvError::InvalidConfig {
                field,
                value: value.to_string(),
                reason,
            }
        }
        let pos = |field, v: f32| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(field, v, "must be finite and > 0"))
            }
        };
        if self.n_links == 0 {
            return Err(bad("n_links", 0, "must be at least 1"));
        }
        if self.solver_iterations == 0 {
            return Err(bad("solver_iterations", 0, "must be at least 1"));
        }
        if self.max_steps == 0 {
            return Err(bad("max_steps", 0, "must be at least 1"));
        }
        pos("link_mass", self.link_mass)?;
        pos("link_length", self.link_length)?;
        pos("link_width", self.link_width)?;
        pos("fps", self.fps)?;
        pos("threshold", self.threshold)?;
        pos("max_joint_velocity", self.max_joint_velocity)?;
        pos("max_joint_torque", self.max_joint_torque)?;
        pos("motor_factor", self.motor_factor)?;
        pos("target_radius_fraction", self.target_radius_fraction)?;
        if !self.gravity.is_finite() {
            return Err(bad("gravity", self.gravity, "must be finite"));
        }
        if !self.reach_reward.is_finite() {
            return Err(bad("reach_reward", self.reach_reward, "must be finite"));
        }
        Ok(())
    }
}

/// Wraps an angle into `[0, 2 pi)`. `rem_euclid` of a tiny negative `f32` rounds up to exactly
/// `2 pi`; that value is folded to 0 so the interval really is half-open.
pub fn wrap_angle(a: f32) -> f32 {
    let w = a.rem_euclid(std::f32::consts::TAU);
    if w >= std::f32::consts::TAU { 0.0 } else { w }
}

/// Forward kinematics: the joint positions `p_1 .. p_N` (the last one is the end effector) of
/// links with absolute clockwise-from-down angles `thetas` and length `link_length`.
pub fn forward_kinematics(thetas: &[f32], link_length: f32) -> Vec<[f32; 2]> {
    let mut p = [0.0f32, 0.0];
    thetas
        .iter()
        .map(|&t| {
            p[0] -= link_length * t.sin();
            p[1] -= link_length * t.cos();
            p
        })
        .collect()
}

/// The arm environment. Construct with [`ArmEnv::new`]; it is reset and ready to step.
pub struct ArmEnv {
    config: ArmConfig,
    obs_space: BoxSpace,
    act_space: BoxSpace,
    rng: ChaCha8Rng,
    world: PhysicsWorld,
    links: Vec<RigidBodyHandle>,
    joints: Vec<MultibodyJointHandle>,
    target: [f32; 2],
    steps: usize,
    done: bool,
    last_reward: f32,
    episode_return: f64,
    trail: Vec<[f32; 2]>,
}

impl ArmEnv {
    /// A new arm, reset with `seed`.
    pub fn new(config: ArmConfig, seed: u64) -> Result<Self, EnvError> {
        config.validate()?;
        let n = config.n_links;
        let r = config.reach();
        let mut obs_low = vec![-r; 4];
        let mut obs_high = vec![r; 4];
        obs_low.extend(std::iter::repeat_n(0.0, n));
        obs_high.extend(std::iter::repeat_n(std::f32::consts::TAU, n));
        let mut env = Self {
            obs_space: BoxSpace {
                low: obs_low,
                high: obs_high,
            },
            act_space: BoxSpace::uniform(n, -1.0, 1.0),
            rng: ChaCha8Rng::seed_from_u64(seed),
            world: PhysicsWorld::new(),
            links: Vec::with_capacity(n),
            joints: Vec::with_capacity(n),
            target: [0.0; 2],
            steps: 0,
            done: false,
            last_reward: 0.0,
            episode_return: 0.0,
            trail: Vec::with_capacity(config.max_steps + 1),
            config,
        };
        env.reset_episode(None);
        Ok(env)
    }

    /// The configuration this environment was made with.
    pub fn config(&self) -> &ArmConfig {
        &self.config
    }

    /// The current target position.
    pub fn target(&self) -> [f32; 2] {
        self.target
    }

    /// Moves the target (for tests and demonstrations); the episode continues.
    pub fn set_target(&mut self, target: [f32; 2]) {
        self.target = target;
    }

    /// Steps taken in the current episode.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Absolute link angles, clockwise from the downward vertical, in `[0, 2 pi)`.
    pub fn angles(&self) -> impl Iterator<Item = f32> + '_ {
        self.links
            .iter()
            .map(|h| wrap_angle(-self.world.bodies[*h].rotation().angle()))
    }

    /// Absolute angular velocities of the links, counter-clockwise positive (rapier's sign).
    pub fn angular_velocities(&self) -> Vec<f32> {
        self.links
            .iter()
            .map(|h| self.world.bodies[*h].angvel())
            .collect()
    }

    /// Joint positions `p_1 .. p_N` as simulated (the last is the end effector).
    pub fn joint_positions(&self) -> impl Iterator<Item = [f32; 2]> + '_ {
        let tip = Vector::new(0.0, -self.config.link_length);
        self.links.iter().map(move |h| {
            let p = self.world.bodies[*h].position().transform_point(tip);
            [p.x, p.y]
        })
    }

    /// The end-effector position.
    pub fn end_effector(&self) -> [f32; 2] {
        let h = self.links[self.links.len() - 1];
        let p = self.world.bodies[h]
            .position()
            .transform_point(Vector::new(0.0, -self.config.link_length));
        [p.x, p.y]
    }

    /// A snapshot for drawing.
    pub fn view(&self) -> ArmView {
        let mut joints = vec![[0.0, 0.0]];
        joints.extend(self.joint_positions());
        ArmView {
            joints,
            target: self.target,
            threshold: self.config.threshold,
            reach: self.config.reach(),
            link_width: self.config.link_width,
            trail: self.trail.clone(),
            step: self.steps,
            last_reward: self.last_reward,
            episode_return: self.episode_return,
        }
    }

    /// The observation of the arm as it stands (`[target, end effector, joint angles]`) into
    /// `obs` (of the observation space's length), as `reset_into` and `step_into` write it.
    pub fn observe_into(&self, obs: &mut [f32]) {
        let e = self.end_effector();
        obs[0] = self.target[0];
        obs[1] = self.target[1];
        obs[2] = e[0];
        obs[3] = e[1];
        for (o, a) in obs[4..].iter_mut().zip(self.angles()) {
            *o = a;
        }
    }

    /// Rebuilds the world with the arm hanging at rest and draws a new target.
    fn reset_episode(&mut self, seed: Option<u64>) {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        let c = &self.config;
        // Uniform in area: radius R sqrt(U).
        let radius = c.target_radius_fraction * c.reach() * self.rng.random::<f32>().sqrt();
        let angle = std::f32::consts::TAU * self.rng.random::<f32>();
        self.target = [radius * angle.cos(), radius * angle.sin()];

        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, c.gravity);
        world.integration_parameters.dt = c.dt();
        world.integration_parameters.num_internal_pgs_iterations = c.solver_iterations;
        let l = c.link_length;
        // A uniform rectangle hanging from its top edge: centre of mass at (0, -L/2).
        let inertia = c.link_mass * (c.link_width * c.link_width + l * l) / 12.0;
        let mprops = MassProperties::new(Vector::new(0.0, -l / 2.0), c.link_mass, inertia);
        let ground = world.insert_body(RigidBodyBuilder::fixed());
        self.links.clear();
        self.joints.clear();
        let mut parent = ground;
        for i in 0..c.n_links {
            let body = world.insert_body(
                RigidBodyBuilder::dynamic()
                    .translation(Vector::new(0.0, -(i as f32) * l))
                    .additional_mass_properties(mprops)
                    .can_sleep(false),
            );
            let anchor1 = if i == 0 {
                Vector::ZERO
            } else {
                Vector::new(0.0, -l)
            };
            let joint = RevoluteJointBuilder::new()
                .local_anchor1(anchor1)
                .local_anchor2(Vector::ZERO)
                .contacts_enabled(false)
                .motor_velocity(0.0, c.motor_factor)
                .motor_max_force(c.max_joint_torque);
            let handle = world
                .insert_multibody_joint(parent, body, joint)
                .expect("a chain from a fixed root is a valid multibody");
            self.links.push(body);
            self.joints.push(handle);
            parent = body;
        }
        self.world = world;
        self.steps = 0;
        self.done = false;
        self.last_reward = 0.0;
        self.episode_return = 0.0;
        self.trail.clear();
        let e = self.end_effector();
        self.trail.push(e);
    }

    fn check_state(&self) -> Result<(), EnvError> {
        if let Some(h) = self.world.quarantine().bodies().first() {
            let link = self.links.iter().position(|l| l == h).unwrap_or(usize::MAX);
            return Err(EnvError::NonFiniteState {
                step: self.steps,
                link,
            });
        }
        let l = self.config.link_length;
        let mut prev_tip = Vector::ZERO;
        for (i, h) in self.links.iter().enumerate() {
            let b = &self.world.bodies[*h];
            let pose = b.position();
            if !(pose.translation.is_finite()
                && b.rotation().angle().is_finite()
                && b.angvel().is_finite())
            {
                return Err(EnvError::NonFiniteState {
                    step: self.steps,
                    link: i,
                });
            }
            let gap = (pose.translation - prev_tip).length();
            if gap > 1e-3 {
                return Err(EnvError::JointDrift {
                    joint: i,
                    gap,
                    step: self.steps,
                });
            }
            prev_tip = pose.transform_point(Vector::new(0.0, -l));
        }
        Ok(())
    }
}

impl Env for ArmEnv {
    fn observation_space(&self) -> &BoxSpace {
        &self.obs_space
    }

    fn action_space(&self) -> &BoxSpace {
        &self.act_space
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        let expected = self.obs_space.dim();
        if obs.len() != expected {
            return Err(EnvError::ObsLength {
                expected,
                got: obs.len(),
            });
        }
        self.reset_episode(seed);
        self.observe_into(obs);
        Ok(())
    }

    fn step_into(&mut self, action: &[f32], obs: &mut [f32]) -> Result<Transition, EnvError> {
        let n = self.config.n_links;
        if action.len() != n {
            return Err(EnvError::ActionLength {
                expected: n,
                got: action.len(),
            });
        }
        if obs.len() != self.obs_space.dim() {
            return Err(EnvError::ObsLength {
                expected: self.obs_space.dim(),
                got: obs.len(),
            });
        }
        if let Some((index, &value)) = action.iter().enumerate().find(|(_, a)| !a.is_finite()) {
            return Err(EnvError::NonFiniteAction { index, value });
        }
        if self.done {
            return Err(EnvError::EpisodeOver { steps: self.steps });
        }
        for (h, &a) in self.joints.iter().zip(action) {
            let target_vel = self.config.max_joint_velocity * a.clamp(-1.0, 1.0);
            let (mb, id) = self
                .world
                .multibody_joints
                .get_mut(*h)
                .expect("joint handles stay valid");
            let link = mb.link_mut(id).expect("link ids stay valid");
            link.joint.data.set_motor_velocity(
                JointAxis::AngX,
                target_vel,
                self.config.motor_factor,
            );
        }
        self.world.step();
        self.steps += 1;
        self.check_state()?;

        let e = self.end_effector();
        self.trail.push(e);
        let d = ((e[0] - self.target[0]).powi(2) + (e[1] - self.target[1]).powi(2)).sqrt();
        let terminated = d <= self.config.threshold;
        let reward = if terminated {
            self.config.reach_reward
        } else {
            -d
        };
        let truncated = !terminated && self.steps >= self.config.max_steps;
        self.done = terminated || truncated;
        self.last_reward = reward;
        self.episode_return += reward as f64;
        self.observe_into(obs);
        Ok(Transition {
            reward,
            terminated,
            truncated,
        })
    }

    fn render(&self, width: u32, height: u32) -> Result<Frame, EnvError> {
        render_rgb(&self.view(), width, height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::{PI, TAU};

    fn env(seed: u64) -> ArmEnv {
        ArmEnv::new(ArmConfig::default(), seed).unwrap()
    }

    #[test]
    fn defaults_are_the_papers_table_1() {
        let c = ArmConfig::default();
        assert_eq!(
            (c.n_links, c.link_mass, c.link_length, c.link_width),
            (2, 0.01, 0.5, 0.1)
        );
        assert_eq!((c.max_steps, c.fps, c.threshold), (250, 50.0, 0.25));
        assert_eq!(
            (c.max_joint_velocity, c.max_joint_torque, c.gravity),
            (2.5, 1000.0, -9.81)
        );
        assert_eq!(c.dt(), 0.02);
        assert_eq!(c.reach(), 1.0);
    }

    #[test]
    fn config_toml_round_trip_and_rejections() {
        let c: ArmConfig = toml::from_str("n_links = 3\nthreshold = 0.1").unwrap();
        assert_eq!((c.n_links, c.threshold, c.link_length), (3, 0.1, 0.5));
        let back: ArmConfig = toml::from_str(&toml::to_string(&c).unwrap()).unwrap();
        assert_eq!(back, c);
        assert!(
            toml::from_str::<ArmConfig>("treshold = 0.1").is_err(),
            "unknown fields are rejected"
        );
        let bad = ArmConfig {
            link_length: -1.0,
            ..Default::default()
        };
        assert!(matches!(
            ArmEnv::new(bad, 0),
            Err(EnvError::InvalidConfig {
                field: "link_length",
                ..
            })
        ));
        let bad = ArmConfig {
            n_links: 0,
            ..Default::default()
        };
        assert!(matches!(
            ArmEnv::new(bad, 0),
            Err(EnvError::InvalidConfig {
                field: "n_links",
                ..
            })
        ));
    }

    #[test]
    fn wrap_angle_is_half_open() {
        assert_eq!(wrap_angle(0.0), 0.0);
        assert_eq!(wrap_angle(TAU), 0.0);
        // -1e-9 rem_euclid TAU rounds to exactly TAU in f32: folded to 0.
        assert_eq!(wrap_angle(-1e-9), 0.0);
        assert!((wrap_angle(-PI / 2.0) - 1.5 * PI).abs() < 1e-6);
    }

    #[test]
    fn forward_kinematics_closed_form() {
        // theta = pi/2 (link 1 points left), phi = pi (link 2 points up):
        // x_e = -L (sin theta + sin phi) = -0.5, y_e = -L (cos theta + cos phi) = +0.5.
        let p = forward_kinematics(&[PI / 2.0, PI], 0.5);
        assert!((p[0][0] + 0.5).abs() < 1e-6 && p[0][1].abs() < 1e-6);
        assert!((p[1][0] + 0.5).abs() < 1e-6 && (p[1][1] - 0.5).abs() < 1e-6);
    }

    #[test]
    fn end_effector_is_forward_kinematics_of_the_observed_angles() {
        for n_links in [2, 3] {
            let mut e = ArmEnv::new(
                ArmConfig {
                    n_links,
                    ..Default::default()
                },
                7,
            )
            .unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(1);
            let mut obs = e.reset(Some(3));
            assert_eq!(obs.len(), 4 + n_links);
            for _ in 0..200 {
                let a: Vec<f32> = (0..n_links)
                    .map(|_| rng.random_range(-1.0f32..1.0))
                    .collect();
                let t = e.step_into(&a, &mut obs).unwrap();
                let fk = forward_kinematics(&obs[4..], 0.5);
                let ee = fk[n_links - 1];
                assert!(
                    (ee[0] - obs[2]).abs() < 1e-5 && (ee[1] - obs[3]).abs() < 1e-5,
                    "{ee:?} vs {obs:?}"
                );
                for (p, q) in fk.iter().zip(e.joint_positions()) {
                    assert!((p[0] - q[0]).abs() < 1e-5 && (p[1] - q[1]).abs() < 1e-5);
                }
                assert!(obs[4..].iter().all(|a| (0.0..TAU).contains(a)));
                if t.done() {
                    e.reset_into(None, &mut obs).unwrap();
                }
            }
        }
    }

    #[test]
    fn reset_hangs_down_at_rest_and_targets_are_uniform_in_area() {
        let mut e = env(11);
        let r = 0.95f64; // 0.95 x reach 1 m
        let mut sum_r2 = 0.0f64;
        let n = 4000;
        for _ in 0..n {
            let obs = e.reset(None);
            assert_eq!(&obs[2..], &[0.0, -1.0, 0.0, 0.0]);
            assert!(e.angular_velocities().iter().all(|w| *w == 0.0));
            let r2 = (obs[0] * obs[0] + obs[1] * obs[1]) as f64;
            assert!(r2 <= r * r * (1.0 + 1e-6));
            sum_r2 += r2 / (r * r);
        }
        // Uniform in area: r^2 / R^2 ~ U(0, 1), mean 1/2, standard error sqrt(1/12 / 4000) = 0.0046.
        let mean = sum_r2 / n as f64;
        assert!((mean - 0.5).abs() < 0.02, "mean r^2/R^2 = {mean}");
    }

    #[test]
    fn motor_reaches_target_speed_in_one_step_and_the_other_joint_holds() {
        let v = 2.5;
        // (action, expected absolute angular velocities, CCW positive): joint 2 is relative.
        let cases = [
            ([1.0, 0.0], [v, v]),
            ([0.0, -1.0], [0.0, -v]),
            ([1.0, -1.0], [v, 0.0]),
            ([-1.0, 1.0], [-v, 0.0]),
        ];
        for (a, w) in cases {
            let mut e = env(0);
            let before: Vec<f32> = e.angles().collect();
            e.step(&a).unwrap();
            let got = e.angular_velocities();
            for k in 0..2 {
                assert!(
                    (got[k] - w[k]).abs() < 0.01,
                    "action {a:?}: w = {got:?}, expected {w:?}"
                );
            }
            // Clockwise angles move by -w dt.
            for (k, after) in e.angles().enumerate() {
                let moved = (after - before[k] + PI).rem_euclid(TAU) - PI;
                assert!((moved + w[k] * 0.02).abs() < 2e-3, "link {k} moved {moved}");
            }
        }
    }

    #[test]
    fn actions_are_clipped_and_bad_actions_are_errors() {
        let (mut a, mut b) = (env(4), env(4));
        assert_eq!(a.step(&[5.0, -7.0]).unwrap(), b.step(&[1.0, -1.0]).unwrap());
        assert!(
            matches!(a.step(&[f32::NAN, 0.0]), Err(EnvError::NonFiniteAction { index: 0, value }) if value.is_nan())
        );
        assert!(matches!(
            a.step(&[0.0, f32::INFINITY]),
            Err(EnvError::NonFiniteAction { index: 1, .. })
        ));
        assert_eq!(
            a.step(&[0.0]),
            Err(EnvError::ActionLength {
                expected: 2,
                got: 1
            })
        );
        let mut short = [0.0f32; 5];
        assert_eq!(
            a.step_into(&[0.0, 0.0], &mut short),
            Err(EnvError::ObsLength {
                expected: 6,
                got: 5
            })
        );
        // The failed calls did not advance the episode.
        assert_eq!(a.steps(), 1);
    }

    #[test]
    fn reward_and_termination() {
        let mut e = env(0);
        // Target far away (top of the disk): reward is -d, d from the observation.
        e.set_target([0.0, 0.9]);
        let s = e.step(&[0.0, 0.0]).unwrap();
        let d = ((s.obs[2] - 0.0).powi(2) + (s.obs[3] - 0.9).powi(2)).sqrt();
        assert_eq!(s.reward, -d);
        assert!(d > 1.8 && !s.terminated && !s.truncated);
        // Target 0.2 m from the hanging end effector (0, -1): within the threshold 0.25.
        e.set_target([0.0, -0.8]);
        let s = e.step(&[0.0, 0.0]).unwrap();
        assert_eq!((s.reward, s.terminated, s.truncated), (5.0, true, false));
        assert_eq!(e.step(&[0.0, 0.0]), Err(EnvError::EpisodeOver { steps: 2 }));
    }

    #[test]
    fn truncation_after_250_steps() {
        let mut e = env(0);
        e.set_target([0.0, 0.9]);
        let mut ret = 0.0f64;
        for k in 1..=250 {
            let s = e.step(&[0.0, 0.0]).unwrap();
            ret += s.reward as f64;
            assert!(!s.terminated);
            assert_eq!(s.truncated, k == 250, "step {k}");
        }
        assert!(ret < -250.0 * 1.8);
        assert!(matches!(
            e.step(&[0.0, 0.0]),
            Err(EnvError::EpisodeOver { steps: 250 })
        ));
        e.reset(None);
        assert!(e.step(&[0.0, 0.0]).is_ok());
    }

    #[test]
    fn same_seed_same_episodes_bit_for_bit() {
        let run = |seed: u64| {
            let mut e = env(seed);
            let mut rng = ChaCha8Rng::seed_from_u64(99);
            let mut trace = e.reset(Some(seed));
            let mut obs = vec![0.0; 6];
            for _ in 0..600 {
                let a = [
                    rng.random_range(-1.0f32..1.0),
                    rng.random_range(-1.0f32..1.0),
                ];
                let t = e.step_into(&a, &mut obs).unwrap();
                trace.extend_from_slice(&obs);
                trace.push(t.reward);
                if t.done() {
                    e.reset_into(None, &mut obs).unwrap();
                    trace.extend_from_slice(&obs);
                }
            }
            trace.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5), run(6));
    }

    #[test]
    fn hinges_do_not_drift() {
        let mut e = env(2);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut obs = e.reset(None);
        let mut worst = 0.0f32;
        for _ in 0..2000 {
            // Bang-bang actions: the hardest case for the joints.
            let a = [
                if rng.random::<bool>() { 1.0 } else { -1.0 },
                if rng.random::<bool>() { 1.0 } else { -1.0 },
            ];
            let t = e.step_into(&a, &mut obs).unwrap();
            // Joint 1 at the origin, joint 2 at link 1's tip.
            let b0 = &e.world.bodies[e.links[0]];
            let b1 = &e.world.bodies[e.links[1]];
            let tip0 = b0.position().transform_point(Vector::new(0.0, -0.5));
            worst = worst
                .max(b0.translation().length())
                .max((b1.translation() - tip0).length());
            if t.done() {
                e.reset_into(None, &mut obs).unwrap();
            }
        }
        assert!(worst < 1e-4, "hinge gap {worst} m");
    }

    #[test]
    fn render_draws_something() {
        let e = env(0);
        let f = e.render(96, 96).unwrap();
        assert_eq!(f.rgb.len(), 96 * 96 * 3);
        assert!(f.rgb.iter().any(|&b| b < 200), "not a blank frame");
    }
}
