//! What every plot shares: the TrueType font its labels use, read from the system once
//! (plotters' `ttf` text needs real font bytes, and none are bundled), and how a family of
//! points is drawn and named in the legend.

use std::sync::OnceLock;

use anyhow::{Result, anyhow};
use plotters::prelude::*;
use plotters::style::FontStyle;

/// A panel with f64 axes (linear or log).
pub(crate) type Panel<'a, X, Y> = ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>;

/// Draws `line` as a line and `points` as dots in `colour`, named `label` in the legend.
pub(crate) fn family<'a, X, Y>(
    chart: &mut Panel<'a, X, Y>,
    label: &str,
    colour: RGBColor,
    line: Vec<(f64, f64)>,
    points: &[(f64, f64)],
    radius: i32,
) -> std::result::Result<(), Box<dyn std::error::Error + 'a>>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    chart
        .draw_series(LineSeries::new(line, colour.stroke_width(2)))?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(3)));
    chart.draw_series(points.iter().map(|p| Circle::new(*p, radius, colour.filled())))?;
    Ok(())
}

/// The legend, upper right on a translucent white box.
pub(crate) fn legend<'a, X, Y>(
    chart: &mut Panel<'a, X, Y>,
) -> std::result::Result<(), Box<dyn std::error::Error + 'a>>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(120, 120, 120))
        .label_font(("sans-serif", 13))
        .draw()?;
    Ok(())
}

/// Registers the font as plotters' "sans-serif".
pub(crate) fn register() -> Result<()> {
    plotters::style::register_font("sans-serif", FontStyle::Normal, font()?)
        .map_err(|_| anyhow!("the plot's font could not be read as TrueType"))
}

/// The font file for the labels: `PHYSSKIN_FONT`, else the first of the usual system
/// fonts. Read once and kept for the process (plotters wants `'static` bytes).
pub(crate) fn font() -> Result<&'static [u8]> {
    static FONT: OnceLock<std::result::Result<&'static [u8], String>> = OnceLock::new();
    let found = FONT.get_or_init(|| {
        let mut candidates: Vec<std::path::PathBuf> =
            std::env::var_os("PHYSSKIN_FONT").map(Into::into).into_iter().collect();
        candidates.extend(
            [
                "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
                "/usr/share/fonts/TTF/DejaVuSans.ttf",
                "/usr/share/fonts/dejavu/DejaVuSans.ttf",
                "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
                "/usr/share/fonts/liberation-sans/LiberationSans-Regular.ttf",
                "/Library/Fonts/Arial.ttf",
                "/System/Library/Fonts/Supplemental/Arial.ttf",
                "C:\\Windows\\Fonts\\arial.ttf",
            ]
            .map(Into::into),
        );
        for path in &candidates {
            if let Ok(bytes) = std::fs::read(path) {
                return Ok(&*Box::leak(bytes.into_boxed_slice()));
            }
        }
        Err("no TrueType font found for the plot's labels; install one (Debian: apt-get install \
             fonts-dejavu-core) or set PHYSSKIN_FONT=/path/to/font.ttf"
            .to_string())
    });
    found.clone().map_err(|e| anyhow!(e))
}
