/// Linear warm-up to `peak`, then cosine decay to `final_lr` (PAPER.md §3). The warm-up is
/// load-bearing: a constant peak rate from step 0 collapses the columns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearningRateSchedule {
    /// Peak rate, reached at the end of the warm-up.
    pub peak: f64,
    /// Rate at the last step.
    pub final_lr: f64,
    /// Warm-up steps (≥ 1).
    pub warmup_steps: usize,
    /// Total steps.
    pub total_steps: usize,
}

impl LearningRateSchedule {
    /// The rate for 0-based `step`.
    pub fn at(&self, step: usize) -> f64 {
        let w = self.warmup_steps.max(1);
        if step < w {
            return self.peak * (step + 1) as f64 / w as f64;
        }
        let span = self.total_steps.saturating_sub(w).max(1) as f64;
        let t = ((step - w) as f64 / span).min(1.0);
        self.final_lr + 0.5 * (self.peak - self.final_lr) * (1.0 + (std::f64::consts::PI * t).cos())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warmup_then_cosine() {
        let s =
            LearningRateSchedule { peak: 1.0, final_lr: 0.1, warmup_steps: 10, total_steps: 110 };
        assert!((s.at(0) - 0.1).abs() < 1e-12);
        assert!((s.at(9) - 1.0).abs() < 1e-12);
        assert!((s.at(10) - 1.0).abs() < 1e-12);
        assert!((s.at(60) - 0.55).abs() < 1e-12);
        assert!((s.at(110) - 0.1).abs() < 1e-12);
        assert!((1..110).all(|i| s.at(i) <= s.at(i - 1) + 1e-12 || i < 10));
    }
}
