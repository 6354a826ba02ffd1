//! One episode of the deterministic benchmark policy, rendered as an animated GIF (and,
//! optionally, PNG frames).
//!
//! `cargo run --release --example benchmark -- [OUT.gif] [SEED] [FRAMES_DIR]`

use qsac::rl::benchmark::{DEFAULT_C1, DEFAULT_C2, IkPolicy};
use qsac::rl::env::render::EpisodeRecorder;
use qsac::rl::env::{ArmConfig, ArmEnv, Env};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let out = args
        .next()
        .unwrap_or_else(|| "benchmark_episode.gif".into());
    let seed: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(0);
    let frames_dir = args.next();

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
