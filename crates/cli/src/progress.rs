//! What the binary prints while the libraries work: progress bars and lines, and each
//! stage's summary. [`Printer`] is the terminal's [`Progress`].

use indicatif::{ProgressBar, ProgressStyle};
use physskin_lab::Progress;
use physskin_runtime::{FrameLog, SimulationSummary};
use physskin_train::{PretrainLog, PretrainSummary, StepLog, TrainSummary};

/// Prints progress to the terminal (plain lines when the output is not one).
#[derive(Debug, Clone, Copy)]
pub struct Printer;

impl Progress for Printer {
    fn pretrain(&self, every: usize) -> Box<dyn FnMut(&PretrainLog)> {
        Box::new(print_pretrain(every))
    }
    fn pretrained(&self, summary: &PretrainSummary) {
        print_pretrain_summary(summary)
    }
    fn train(&self, every: usize) -> Box<dyn FnMut(&StepLog)> {
        Box::new(print_step(every))
    }
    fn trained(&self, summary: &TrainSummary) {
        print_train_summary(summary)
    }
    fn frames(&self) -> Box<dyn FnMut(&FrameLog)> {
        Box::new(print_frame())
    }
    fn simulated(&self, summary: &SimulationSummary) {
        print_sim_summary(summary)
    }
}

/// A progress bar with this template (the default bar if the template does not parse).
pub fn bar(template: &str) -> ProgressBar {
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

/// A progress printer for pre-training.
fn print_pretrain(every: usize) -> impl FnMut(&PretrainLog) {
    let start = std::time::Instant::now();
    move |s| {
        if s.steps_done % every == 0 || s.steps_done == s.total_steps || s.validation_iou.is_some()
        {
            let elapsed = start.elapsed().as_secs_f64();
            let eta = elapsed / s.steps_done as f64 * (s.total_steps - s.steps_done) as f64;
            let iou = s.validation_iou.map_or(String::new(), |v| {
                format!(" | val IoU: volume {:.3}, all {:.3}", v.volume, v.all)
            });
            println!(
                "pretrain {:>5}/{} | BCE {:.4} | acc {:.3}{iou} | {:.0} ms/step | eta {:.0} s",
                s.steps_done, s.total_steps, s.bce, s.accuracy, s.step_ms, eta
            );
        }
    }
}

/// The pre-training summary line.
fn print_pretrain_summary(s: &PretrainSummary) {
    println!(
        "pre-trained {} steps in {:.0} s; validation IoU over {} shapes: volume {:.3} (uniform \
         queries), all queries {:.3}, near-surface {:.3}; training shapes: volume {:.3}, all \
         {:.3}; encoder {}",
        s.steps_done,
        s.seconds,
        s.per_shape.len(),
        s.validation_iou.volume,
        s.validation_iou.all,
        s.validation_iou.near_surface,
        s.train_iou.volume,
        s.train_iou.all,
        s.encoder.display()
    );
}

/// Training progress: an indicatif bar (ETA, current losses) on a terminal, and one line
/// every `every` steps plus one per validation pass, printed above the bar (or plainly
/// when the output is not a terminal, where indicatif draws nothing).
fn print_step(every: usize) -> impl FnMut(&StepLog) {
    let bar = bar("{bar:30} {pos}/{len} steps [{elapsed_precise} < {eta_precise}] {msg}");
    let start = std::time::Instant::now();
    let mut first = None;
    let say = move |bar: &indicatif::ProgressBar, line: String| {
        if bar.is_hidden() { println!("{line}") } else { bar.println(line) }
    };
    move |s: &StepLog| {
        // A resumed run starts counting where its checkpoint left off.
        let first = *first.get_or_insert(s.steps_done - 1);
        if bar.length() != Some(s.total_steps as u64) {
            bar.set_length(s.total_steps as u64);
            bar.reset_eta();
        }
        bar.set_position(s.steps_done as u64);
        let modal =
            if s.modal.is_finite() { format!(" | modal {:.3}", s.modal) } else { String::new() };
        let losses = format!(
            "elastic {:.3e} | orth {:.3e} | smooth {:.3e}{modal} | min cos {:+.3}",
            s.elastic,
            s.orthogonality,
            s.smoothness,
            s.conflict.min_cosine()
        );
        bar.set_message(losses.clone());
        if s.steps_done.is_multiple_of(every)
            || s.steps_done == s.total_steps
            || s.steps_done == first + 1
        {
            let elapsed = start.elapsed().as_secs_f64();
            let per_step = elapsed / (s.steps_done - first) as f64;
            let eta = per_step * (s.total_steps - s.steps_done) as f64;
            say(
                &bar,
                format!(
                    "step {:>5}/{} | {losses} | lr {:.2e} | {:.0} ms/step | eta {:.0} s",
                    s.steps_done, s.total_steps, s.lr, s.step_ms, eta
                ),
            );
        }
        if let Some(v) = &s.validation {
            say(
                &bar,
                format!(
                    "validation at step {}: loss {:.4e} | Ω_orth [×1e-2] {:.4} | κ_log {:.4} | H_spec {:.4} | modal ln λ {:.4} ({} shapes)",
                    s.steps_done,
                    v.mean_loss,
                    100.0 * v.mean_omega,
                    v.mean_kappa_log,
                    v.mean_h_spec,
                    v.mean_modal_log,
                    v.per_shape.len()
                ),
            );
        }
        if s.steps_done == s.total_steps {
            bar.finish_and_clear();
        }
    }
}

/// The training summary: steps, best checkpoint, validation per split.
fn print_train_summary(s: &TrainSummary) {
    println!(
        "trained {} steps ({} ms/step median){}; checkpoint {}",
        s.steps_done,
        s.median_step_ms.round(),
        if s.stopped_by_time_limit { ", stopped by train.time_limit_s" } else { "" },
        s.last_checkpoint.display()
    );
    if let Some(a) = &s.all_reduce {
        println!(
            "data parallel over {} ranks: {:.2} MB of gradient all-reduced per step, {:.1} ms/step median",
            a.ranks,
            a.bytes_per_step as f64 / 1e6,
            a.median_ms
        );
    }
    if let Some((b, dir)) = &s.best {
        println!(
            "best checkpoint: step {} ({} {:.4e}), {}",
            b.steps_done,
            b.metric,
            b.value,
            dir.display()
        );
    }
    for (name, m) in &s.validation {
        println!(
            "validation {name}: Ω_orth {:.4} κ_log {:.4} H_spec {:.4} (N = {})",
            m.omega, m.kappa_log, m.h_spec, m.points
        );
    }
}

/// A progress bar over the scene's frames (ETA, Newton iterations, lowest point); steps
/// that did not converge are printed above it.
fn print_frame() -> impl FnMut(&FrameLog) {
    let bar = bar("{bar:30} {pos}/{len} frames [{elapsed_precise} < {eta_precise}] {msg}");
    move |f| {
        bar.set_length(f.frames as u64);
        bar.set_position(f.frame as u64);
        bar.set_message(format!(
            "{} | {} it | lowest {:+.4} m | {:.1} ms",
            f.object, f.iterations, f.min_height, f.step_ms
        ));
        if matches!(f.status, physskin_sim::StepStatus::RolledBack(_)) {
            bar.println(format!("frame {} {}: {:?}", f.frame, f.object, f.status));
        }
        if f.frame == f.frames {
            bar.finish();
        }
    }
}

/// The simulation summary: bakes, cost, lowest point, pins, files.
fn print_sim_summary(s: &SimulationSummary) {
    for w in &s.warnings {
        eprintln!("warning: {w}");
    }
    for (name, ms) in &s.bake_ms {
        println!("baked {name} in {:.0} ms", ms);
    }
    println!(
        "simulated {} frames ({:.1} ms/step median, {} rolled back, {} contact queries); lowest point {:+.4} m (start {:+.4} m); {} frame files + frames.csv in {}",
        s.frames,
        s.median_step_ms,
        s.rolled_back,
        s.contact_queries,
        s.min_height,
        s.initial_min_height,
        s.frame_files,
        s.out_dir.display()
    );
    if s.max_pin_error > 0.0 {
        println!(
            "pinned points stayed within {:.2e} m of their targets ({:.3} % of the size)",
            s.max_pin_error,
            100.0 * s.max_pin_error / s.size.max(1e-12)
        );
    }
    for f in &s.animation_files {
        println!("wrote {}", f.display());
    }
}
