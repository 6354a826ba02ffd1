//! Drawing the arm: one [`ArmView`] as an image (links, joints, target, threshold circle, trail
//! of the end effector, step and return), to an RGB buffer, a PNG file, or an episode of views
//! to numbered PNG frames and an animated GIF. All files are written atomically.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use super::EnvError;
use crate::plot::{FONT_FAMILY, ensure_fonts, tmp_path, write_png_atomic};

/// A snapshot of the arm for drawing: joint positions from the origin to the end effector,
/// target, threshold, end-effector trail.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmView {
    /// `p_0 = (0, 0)` up to the end effector `p_N`.
    pub joints: Vec<[f32; 2]>,
    /// Target position, in metres.
    pub target: [f32; 2],
    /// Radius around the target that counts as reached, in metres.
    pub threshold: f32,
    /// Total length of the links (sets the drawing's scale), in metres.
    pub reach: f32,
    /// Drawn width of a link, in metres.
    pub link_width: f32,
    /// End-effector positions so far this episode.
    pub trail: Vec<[f32; 2]>,
    /// Steps taken this episode.
    pub step: usize,
    /// Reward of the last step.
    pub last_reward: f32,
    /// Sum of this episode's rewards so far.
    pub episode_return: f64,
}

fn render_err(e: impl std::fmt::Display) -> EnvError {
    EnvError::Render(e.to_string())
}

/// Draws `view` filling `area` (square world window of half-width 1.15 x reach).
pub fn draw_view<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    view: &ArmView,
) -> Result<(), String> {
    let (w, h) = area.dim_in_pixel();
    let side = w.min(h) as f32;
    let half = 1.15 * view.reach;
    let scale = side / (2.0 * half);
    let (cx, cy) = (w as f32 / 2.0, h as f32 / 2.0);
    let px = |p: [f32; 2]| {
        (
            (cx + p[0] * scale).round() as i32,
            (cy - p[1] * scale).round() as i32,
        )
    };
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();

    area.fill(&WHITE).map_err(e)?;
    // Workspace: the reachable disk.
    area.draw(&Circle::new(
        px([0.0, 0.0]),
        (view.reach * scale) as i32,
        RGBColor(220, 220, 220).stroke_width(1),
    ))
    .map_err(e)?;
    // Target and threshold circle.
    let target_px = px(view.target);
    area.draw(&Circle::new(
        target_px,
        (view.threshold * scale) as i32,
        RGBColor(214, 39, 40).mix(0.15).filled(),
    ))
    .map_err(e)?;
    area.draw(&Circle::new(
        target_px,
        (view.threshold * scale) as i32,
        RGBColor(214, 39, 40).stroke_width(1),
    ))
    .map_err(e)?;
    area.draw(&Circle::new(target_px, 4, RGBColor(214, 39, 40).filled()))
        .map_err(e)?;
    // Trail of the end effector.
    if view.trail.len() > 1 {
        area.draw(&PathElement::new(
            view.trail.iter().map(|p| px(*p)).collect::<Vec<_>>(),
            RGBColor(255, 127, 14).stroke_width(2),
        ))
        .map_err(e)?;
    }
    // Links and joints.
    let link_px = ((view.link_width * scale).round() as u32).max(2);
    for pair in view.joints.windows(2) {
        area.draw(&PathElement::new(
            vec![px(pair[0]), px(pair[1])],
            RGBColor(31, 119, 180).stroke_width(link_px),
        ))
        .map_err(e)?;
    }
    for (i, j) in view.joints.iter().enumerate() {
        let color = if i + 1 == view.joints.len() {
            RGBColor(44, 160, 44)
        } else {
            BLACK
        };
        area.draw(&Circle::new(
            px(*j),
            (link_px as i32 / 2).max(3),
            color.filled(),
        ))
        .map_err(e)?;
    }
    let caption = format!(
        "step {}   reward {:+.3}   return {:+.3}",
        view.step, view.last_reward, view.episode_return
    );
    area.draw(&Text::new(
        caption,
        (8, 8),
        (FONT_FAMILY, 16).into_font().color(&BLACK),
    ))
    .map_err(e)?;
    Ok(())
}

/// `view` as an RGB image.
pub fn render_rgb(view: &ArmView, width: u32, height: u32) -> Result<super::Frame, EnvError> {
    ensure_fonts();
    let mut rgb = vec![0u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        draw_view(&root, view).map_err(render_err)?;
        root.present().map_err(render_err)?;
    }
    Ok(super::Frame { width, height, rgb })
}

/// `view` as a PNG file.
pub fn save_png(view: &ArmView, path: &Path, size: (u32, u32)) -> Result<(), EnvError> {
    write_png_atomic(path, size, |root| draw_view(root, view)).map_err(render_err)
}

/// Collects the views of an episode and writes them as frames or a GIF.
#[derive(Default)]
pub struct EpisodeRecorder {
    /// The views pushed so far, one per step.
    pub frames: Vec<ArmView>,
}

impl EpisodeRecorder {
    /// An empty recorder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Add the view of one step.
    pub fn push(&mut self, view: ArmView) {
        self.frames.push(view);
    }

    /// Writes `dir/frame_00000.png`, ... and returns their paths.
    pub fn write_pngs(&self, dir: &Path, size: (u32, u32)) -> Result<Vec<PathBuf>, EnvError> {
        std::fs::create_dir_all(dir)
            .map_err(|err| render_err(format!("{}: {err}", dir.display())))?;
        self.frames
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let p = dir.join(format!("frame_{i:05}.png"));
                save_png(v, &p, size).map(|_| p)
            })
            .collect()
    }

    /// Writes an animated GIF at `fps` frames per second (looping).
    pub fn write_gif(&self, path: &Path, size: (u32, u32), fps: f32) -> Result<(), EnvError> {
        if self.frames.is_empty() {
            return Err(EnvError::Render("no frames recorded".into()));
        }
        ensure_fonts();
        let delay_ms = (1000.0 / fps).round().max(10.0) as u32;
        let tmp = tmp_path(path, "gif");
        let result = (|| {
            let root = BitMapBackend::gif(&tmp, size, delay_ms)
                .map_err(|e| e.to_string())?
                .into_drawing_area();
            for v in &self.frames {
                draw_view(&root, v)?;
                root.present().map_err(|e| e.to_string())?;
            }
            Ok::<(), String>(())
        })();
        match result {
            Ok(()) => std::fs::rename(&tmp, path)
                .map_err(|err| render_err(format!("{}: {err}", path.display()))),
            Err(m) => {
                let _ = std::fs::remove_file(&tmp);
                Err(EnvError::Render(m))
            }
        }
    }
}
