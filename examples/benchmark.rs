//! One episode of the deterministic benchmark policy, rendered as an animated GIF (and,
//! optionally, PNG frames).
//!
//! `cargo run --release --example benchmark -- [--out OUT.gif] [--seed SEED] [--frames DIR]`

use qsac::rl::env::render::EpisodeRecorder;
use qsac::rl::env::{ArmConfig, ArmEnv, Env};
use qsac::rl::ik_policy::{DEFAULT_C1, DEFAULT_C2, IkPolicy};

/// Render one episode of the deterministic benchmark policy.
#[derive(clap::Parser)]
struct Args {
    /// The animated GIF to write.
    #[arg(long, default_value = "benchmark_episode.gif")]
    out: String,
    /// Seed of the episode (it draws the target).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Also write every frame as a PNG into this folder.
    #[arg(long, value_name = "DIR")]
    frames: Option<String>,
}

fn main() -> anyhow::Result<()> {
    let Args {
        out,
        seed,
        frames: frames_dir,
    } = clap::Parser::parse();

    let config = ArmConfig::default();
    let policy = IkPolicy::new(&config, DEFAULT_C1, DEFAULT_C2)?;
    let fps = config.fps;
    let mut env = ArmEnv::new(config, seed)?;
    let mut obs = env.reset(Some(seed));
    let mut rec = EpisodeRecorder::new();
    rec.push(env.view());
    loop {
        let t = env.step_into(&policy.act(&obs), &mut obs)?;
        rec.push(env.view());
        if t.done() {
            println!(
                "{} steps, return {:.3}, solved: {}",
                env.steps(),
                rec.frames.last().map_or(0.0, |v| v.episode_return),
                t.terminated
            );
            break;
        }
    }
    rec.write_gif(std::path::Path::new(&out), (400, 400), fps)?;
    println!("wrote {out}");
    if let Some(dir) = frames_dir {
        let files = rec.write_pngs(std::path::Path::new(&dir), (400, 400))?;
        println!("wrote {} frames to {dir}", files.len());
    }
    Ok(())
}
