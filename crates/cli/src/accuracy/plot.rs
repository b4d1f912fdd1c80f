//! `pareto.png`: error against ms per step on log axes, one colour per method, with decade
//! ticks labelled by a built-in 3 × 5 pixel font (no font files, no system fonts).

use std::path::Path;

use super::Row;

const W: usize = 720;
const H: usize = 480;
const MARGIN: [usize; 4] = [70, 20, 20, 50]; // left, right, top, bottom

/// Glyphs 3 wide × 5 tall, rows top to bottom, bit 2 = left column.
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        '%' => [5, 1, 2, 4, 5],
        '/' => [1, 1, 2, 4, 4],
        'm' => [0, 7, 7, 5, 5],
        's' => [0, 3, 6, 1, 6],
        't' => [2, 7, 2, 2, 3],
        'e' => [0, 7, 7, 4, 7],
        'p' => [0, 7, 5, 7, 4],
        'r' => [0, 6, 4, 4, 4],
        'o' => [0, 7, 5, 5, 7],
        'f' => [3, 2, 7, 2, 2],
        'u' => [0, 5, 5, 5, 7],
        'b' => [4, 7, 5, 5, 7],
        'a' => [0, 7, 1, 7, 7],
        'c' => [0, 7, 4, 4, 7],
        'h' => [4, 7, 5, 5, 5],
        'n' => [0, 7, 5, 5, 5],
        'd' => [1, 7, 5, 5, 7],
        'l' => [2, 2, 2, 2, 3],
        'i' => [2, 0, 2, 2, 2],
        'g' => [7, 5, 7, 1, 7],
        'k' => [4, 5, 6, 5, 5],
        'v' => [0, 5, 5, 5, 2],
        '(' => [1, 2, 2, 2, 1],
        ')' => [4, 2, 2, 2, 4],
        _ => [0; 5],
    }
}

struct Canvas(Vec<u8>);

impl Canvas {
    fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if (0..W as i64).contains(&x) && (0..H as i64).contains(&y) {
            let i = 3 * (y as usize * W + x as usize);
            self.0[i..i + 3].copy_from_slice(&c);
        }
    }

    fn text(&mut self, s: &str, x: i64, y: i64, scale: i64, c: [u8; 3]) {
        for (k, ch) in s.chars().enumerate() {
            for (r, bits) in glyph(ch).iter().enumerate() {
                for col in 0..3 {
                    if bits >> (2 - col) & 1 == 1 {
                        for dy in 0..scale {
                            for dx in 0..scale {
                                let px = x + (k as i64 * 4 + col) * scale + dx;
                                self.set(px, y + r as i64 * scale + dy, c);
                            }
                        }
                    }
                }
            }
        }
    }

    fn line(&mut self, a: (f64, f64), b: (f64, f64), c: [u8; 3]) {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()) as usize).max(1);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            self.set((a.0 + t * (b.0 - a.0)) as i64, (a.1 + t * (b.1 - a.1)) as i64, c);
        }
    }

    fn dot(&mut self, p: (f64, f64), c: [u8; 3]) {
        for dy in -3..=3 {
            for dx in -3..=3 {
                if dx * dx + dy * dy <= 10 {
                    self.set(p.0 as i64 + dx, p.1 as i64 + dy, c);
                }
            }
        }
    }
}

/// Colour of a method: FEM red, the truth black, subspace rows blue.
fn colour(method: &str) -> [u8; 3] {
    match method {
        "fem" => [200, 40, 40],
        "fem (truth)" => [0, 0, 0],
        _ => [30, 90, 200],
    }
}

/// Writes the plot of `rows` (rows with zero error, the truth, sit on the bottom edge).
pub fn write(rows: &[Row], path: &Path) -> anyhow::Result<()> {
    let mut c = Canvas(vec![255; 3 * W * H]);
    let finite: Vec<&Row> =
        rows.iter().filter(|r| r.error.is_finite() && r.ms_per_step > 0.0).collect();
    let err_floor = 1e-3;
    let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY);
    for r in &finite {
        x0 = x0.min(r.ms_per_step.log10());
        x1 = x1.max(r.ms_per_step.log10());
        y0 = y0.min(r.error.max(err_floor).log10());
        y1 = y1.max(r.error.max(err_floor).log10());
    }
    if finite.is_empty() {
        (x0, x1, y0, y1) = (0.0, 1.0, -3.0, 0.0);
    }
    let (x0, x1, y0, y1) =
        (x0.floor(), x1.ceil().max(x0.floor() + 1.0), y0.floor(), y1.ceil().max(y0.floor() + 1.0));
    let px = |v: f64| {
        MARGIN[0] as f64 + (v.log10() - x0) / (x1 - x0) * (W - MARGIN[0] - MARGIN[1]) as f64
    };
    let py = |e: f64| {
        (H - MARGIN[3]) as f64
            - (e.max(err_floor).log10() - y0) / (y1 - y0) * (H - MARGIN[2] - MARGIN[3]) as f64
    };
    let grey = [200, 200, 200];
    let ink = [40, 40, 40];
    for d in x0 as i64..=x1 as i64 {
        let x = px(10f64.powi(d as i32));
        c.line((x, MARGIN[2] as f64), (x, (H - MARGIN[3]) as f64), grey);
        let label = if d >= 0 {
            format!("{}", 10u64.pow(d as u32))
        } else {
            format!("{}", 10f64.powi(d as i32))
        };
        c.text(&label, x as i64 - 6, (H - MARGIN[3] + 8) as i64, 2, ink);
    }
    for d in y0 as i64..=y1 as i64 {
        let y = py(10f64.powi(d as i32));
        c.line((MARGIN[0] as f64, y), ((W - MARGIN[1]) as f64, y), grey);
        let pct = 100.0 * 10f64.powi(d as i32);
        let label = if pct >= 1.0 { format!("{pct:.0}%") } else { format!("{pct}%") };
        c.text(&label, 4, y as i64 - 5, 2, ink);
    }
    c.text("ms/step", (W / 2 - 30) as i64, (H - 18) as i64, 2, ink);
    c.text("error", 4, 4, 2, ink);
    c.text("fem", (W - 150) as i64, 8, 2, colour("fem"));
    c.text("subspace", (W - 100) as i64, 8, 2, colour("subspace"));
    for r in &finite {
        c.dot((px(r.ms_per_step), py(r.error)), colour(&r.method));
    }
    physskin_runtime::output::write_rgb_png(path, &c.0, W as u32, H as u32)?;
    Ok(())
}
